"""UTSim world service."""
