"""Pluggable sense-and-avoid: the interface (protocol) and the built-ins; they are found by utsim.plugins."""
