"""The `utsim` commands, one module per group, each adding its own parsers (`register`)."""
