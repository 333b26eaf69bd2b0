"""UTSim medium service."""
