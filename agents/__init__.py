"""UTSim agents service."""
