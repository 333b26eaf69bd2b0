"""Pluggable sense-and-avoid: the interface (protocol), how algorithms are found (registry), the built-ins."""
