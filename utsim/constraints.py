"""A zone on the wire: the U-space service's dynamic constraints (Constraint in UspaceStep), both ways."""

from __future__ import annotations

import math

import numpy as np

from utsim.errors import WireError
from utsim.proto.utsim_pb2 import Constraint
from utsim.scenario.model import ZONE_KINDS, Zone


def to_wire(zone: Zone) -> Constraint:
    c = Constraint(name=zone.name, kind=zone.kind, floor_m=zone.floor_m, ceiling_m=zone.ceiling_m,
                   radius_m=zone.radius_m)
    if zone.centre is not None:
        c.centre_x, c.centre_y = zone.centre
    else:
        c.polygon.extend(float(v) for corner in zone.polygon for v in corner)
    return c


def from_wire(c: Constraint) -> Zone:
    """The zone a published constraint stands for (no window: it is in force while published); WireError when it
    is no zone."""
    numbers = [c.floor_m, c.ceiling_m, c.centre_x, c.centre_y, c.radius_m, *c.polygon]
    if not all(math.isfinite(v) for v in numbers):
        raise WireError(f"constraint {c.name!r}: a number that is not finite")
    if c.kind not in ZONE_KINDS:
        raise WireError(f"constraint {c.name!r}: kind {c.kind!r} is none of {', '.join(ZONE_KINDS)}")
    if not c.floor_m < c.ceiling_m:
        raise WireError(f"constraint {c.name!r}: floor {c.floor_m:g} m not below ceiling {c.ceiling_m:g} m")
    if len(c.polygon) % 2:
        raise WireError(f"constraint {c.name!r}: {len(c.polygon)} polygon values are not (x, y) pairs")
    corners = np.asarray(c.polygon, float).reshape(-1, 2)
    if not len(corners):
        if c.radius_m <= 0:
            raise WireError(f"constraint {c.name!r}: neither a polygon nor a circle")
        return Zone(c.name, c.kind, c.floor_m, c.ceiling_m, centre=(c.centre_x, c.centre_y), radius_m=c.radius_m,
                    dynamic=True)
    if len(corners) < 3:
        raise WireError(f"constraint {c.name!r}: a polygon of {len(corners)} points")
    polygon = tuple((float(x), float(y)) for x, y in corners.tolist())
    return Zone(c.name, c.kind, c.floor_m, c.ceiling_m, polygon=polygon, dynamic=True)
