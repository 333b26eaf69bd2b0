"""UTSim: a networked co-simulator for UAV air-traffic integration, control and communication.

This package is the contract every service shares: key expressions, message schemas and
their codecs, the clock protocol, zenoh helpers and the scenario model; plus the `utsim`
command.
"""

__version__ = "0.1.0"
