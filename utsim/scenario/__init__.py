"""The scenario model: UTSim XML parsed once into frozen dataclasses."""

from utsim.geo import GeoOrigin
from utsim.scenario.actions import (
                                    Action,
                                    GotoStation,
                                    Land,
                                    Move,
                                    PowerOff,
                                    PowerOn,
                                    Recharge,
                                    Refuel,
                                    SetAltitude,
                                    SetHeading,
                                    SetSpeed,
                                    TakeOff,
                                    Wait,
                                    parse_action,
)
from utsim.scenario.loader import load, loads
from utsim.scenario.model import PassiveObject, Scenario, Station, Uav, UavType
from utsim.scenario.values import Source
from utsim.scenario.writer import dumps

__all__ = [
    "Action", "GotoStation", "Land", "Move", "PowerOff", "PowerOn", "Recharge", "Refuel", "SetAltitude",
    "SetHeading", "SetSpeed", "TakeOff", "Wait", "parse_action",
    "dumps", "load", "loads", "GeoOrigin", "PassiveObject", "Scenario", "Source", "Station", "Uav", "UavType",
]
