"""The scenario's message protocol settings: status-change rules, site scripts, injected malfunctions.

Read after the scene, since scripts and malfunctions name UAVs. Request texts are
the UTSim actions a UAV may be asked to do (change altitude, speed or direction, go
to a station); whether the UAV complies is its own decision at run time (it refuses
what its type cannot do), so a scenario may script a request that will be refused.
"""

from __future__ import annotations

from collections.abc import Mapping

from lxml import etree

from utsim.errors import ScenarioError
from utsim.scenario.actions import Action, GotoStation, SetAltitude, SetHeading, SetSpeed, parse_action
from utsim.scenario.model import Malfunction, MessageRules, ScriptItem
from utsim.scenario.values import Source
from utsim.scenario.xmlread import Reader, children, local

REQUESTABLE = (SetAltitude, SetSpeed, SetHeading, GotoStation)
"""The actions a request may ask of a UAV."""
REQUEST_VERBS = "setAltitude, setSpeed, setHeading, gotoStation"


def request_action(text: str, path: str, line: int | None) -> Action:
    """The action a request asks for; raises ScenarioError if it is not a requestable action."""
    action = parse_action(text, Source(path, line))
    if not isinstance(action, REQUESTABLE):
        raise ScenarioError(path, line, f"request {text!r}: a UAV can be asked only to {REQUEST_VERBS}")
    return action


def message_rules(reader: Reader, el: etree._Element | None) -> MessageRules:
    if el is None:
        return MessageRules()
    d = MessageRules()
    return MessageRules(
        status_check_s=reader.optional_number(el, "statusCheckPeriod", d.status_check_s),
        altitude_change_m=reader.optional_number(el, "altitudeChange", d.altitude_change_m),
        direction_change_deg=reader.optional_number(el, "directionChange", d.direction_change_deg),
        speed_change_mps=reader.optional_number(el, "speedChange", d.speed_change_mps),
        status_min_interval_s=reader.optional_number(el, "statusMinInterval", d.status_min_interval_s),
        request_timeout_s=reader.optional_number(el, "requestTimeout", d.request_timeout_s),
        request_retries=int(reader.optional_number(el, "requestRetries", d.request_retries)))


def _uav_id(reader: Reader, el: etree._Element, name: str, uav_ids: Mapping[str, int]) -> int:
    uav = uav_ids.get(name)
    if uav is None:
        raise reader.error(el, f"<{local(el)}> names UAV {name!r}, which the scenario does not have")
    return uav


def script(reader: Reader, el: etree._Element, uav_ids: Mapping[str, int]) -> tuple[ScriptItem, ...]:
    """The <script> of a ground station or satellite, in time order (file order among equal times)."""
    node = reader.child(el, "script")
    if node is None:
        return ()
    items = []
    for item in children(node):
        text = (item.text or "").strip()
        time_s = reader.attribute_number(item, "time")
        if local(item) == "request":
            request_action(text, reader.path, item.sourceline)
            target = _uav_id(reader, item, (item.get("to") or "").strip(), uav_ids)
            items.append(ScriptItem(time_s, "request", text, reader.source(item), target))
        else:
            items.append(ScriptItem(time_s, "broadcast", text, reader.source(item)))
    return tuple(sorted(items, key=lambda i: i.time_s))


def malfunctions(reader: Reader, env: etree._Element | None, uav_ids: Mapping[str, int]) -> tuple[Malfunction, ...]:
    """Every <malfunction> of the environment; each needs exactly one of time and ratePerHour."""
    if env is None:
        return ()
    out = []
    for el in children(env, "malfunction"):
        at, rate = el.get("time"), el.get("ratePerHour")
        if (at is None) == (rate is None):
            raise reader.error(el, "<malfunction> needs exactly one of time=\"SECONDS\" and ratePerHour=\"RATE\"")
        name = el.get("uav")
        uav = _uav_id(reader, el, name.strip(), uav_ids) if name is not None else 0
        out.append(Malfunction((el.text or "").strip(), el.get("response", "land"), reader.source(el), uav,
                               reader.attribute_number(el, "time") if at is not None else None,
                               reader.attribute_number(el, "ratePerHour") if rate is not None else 0.0))
    return tuple(out)
