"""UTSim recorder service."""
