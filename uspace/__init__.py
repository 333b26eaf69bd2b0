"""UTSim U-space service: flight authorisation by strategic deconfliction of operational intents."""
