"""The scenario model: UTSim XML parsed once into frozen dataclasses."""

from utsim.scenario.actions import Action, Land, Move, PowerOff, PowerOn, SetSpeed, TakeOff, Wait, parse_action
from utsim.scenario.loader import load, loads
from utsim.scenario.model import PassiveObject, Scenario, Source, Uav, UavType

__all__ = [
    "Action", "Land", "Move", "PowerOff", "PowerOn", "SetSpeed", "TakeOff", "Wait", "parse_action",
    "load", "loads", "PassiveObject", "Scenario", "Source", "Uav", "UavType",
]
