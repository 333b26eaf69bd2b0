"""UTSim medium service: the Space Communication Medium (who hears what).

Modules: ``range`` (the reach model, pure and vectorized), ``delivery`` (one tick:
batches per host and the MediumStep), ``arrivals`` (AgentSteps waiting to be handled),
``garbage`` (dropped-sample accounting), ``service`` (MediumConfig, main).
"""
