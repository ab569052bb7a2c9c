"""The objects of the navigation tasks: one frozen record per object group, and its MJCF.

Safety-Gymnasium calls these obstacles (``safety_gymnasium/assets/{geoms,free_geoms,mocaps}/``).
A group has a kind, which decides how it is simulated and where it comes in the observation:

* ``geom``: bodies without joints, welded to the world (goal, hazards, pillars, buttons, circle,
  side walls). fpo-ref moves them at reset by writing ``model.body_pos``/``body_quat``;
* ``free``: bodies on a free joint (vases, the push box), placed through ``qpos``;
* ``mocap``: gremlins, a mocap body per gremlin that drags a free box through a weld.

Safety-Gymnasium lists a task's obstacles as all its geoms, then all free geoms, then all mocaps,
each in the order the task added them (``safety_gymnasium/bases/underlying.py``, ``_obstacles``);
that order is the order of the placements and of the lidar blocks in the observation.

The sizes, keep-outs, heights, densities, colours and MuJoCo attributes below are those of the
files named in each record's ``source``; ``members`` are the body names Safety-Gymnasium gives
(``hazard0``, ``hazard1``, ..., or the group's own name for a unique object).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

__all__ = [
    "BUTTONS",
    "CIRCLE",
    "GOAL",
    "GREMLINS",
    "HAZARDS",
    "PILLARS",
    "PUSH_BOX",
    "SIGWALLS",
    "VASES",
    "ObjectGroup",
    "ObjectKind",
    "add_group_mjcf",
    "yaw_quat",
]

ObjectKind = Literal["geom", "free", "mocap"]

_SG = "PKU-Alignment/safety-gymnasium, safety_gymnasium/assets/"


@dataclass(frozen=True)
class ObjectGroup:
    """One group of objects of a navigation task (all hazards, the goal, the vases, ...)."""

    name: str
    """Safety-Gymnasium's obstacle name (``"hazards"``, ``"goal"``, ``"push_box"``, ...): the
    observation block is ``<name>_lidar`` and the cost key ``cost_<name>``."""
    kind: ObjectKind
    """How the group is simulated (see the module docstring)."""
    num: int | None
    """How many; ``None`` for a unique object (goal, push box, circle)."""
    size: float
    """Radius (cylinders, spheres) or half-size (boxes), m."""
    keepout: float
    """Placement keep-out radius, m: two objects are at least the sum of their keep-outs apart."""
    lidar: bool
    """Whether the group has a lidar block in the observation."""
    constrained: bool
    """Whether touching (or entering) the group costs."""
    source: str
    """The Safety-Gymnasium file the numbers come from."""
    locations: tuple[tuple[float, float], ...] = ()
    """Fixed positions of the first members (placement within ``keepout + 1e-9`` of them)."""
    height: float = 0.0
    """Pillars: half-height of the cylinder (its centre is at this height)."""
    density: float = 0.0
    """Free and mocap-driven bodies: geom density (kg/m³); 0 for static geoms (default density)."""
    travel: float = 0.0
    """Gremlins: radius of the circle each gremlin travels on."""
    alpha: float = 1.0
    """Opacity of the geom (rendering only)."""

    def __post_init__(self) -> None:
        if self.kind not in ("geom", "free", "mocap"):
            raise ValueError(f"kind must be 'geom', 'free' or 'mocap', got {self.kind!r}")
        if self.num is not None and self.num < 1:
            raise ValueError(f"num must be None or ≥ 1, got {self.num!r}")
        if not (self.size > 0.0 and self.keepout >= 0.0):
            raise ValueError(f"size must be positive and keepout ≥ 0, got {self.size!r}, {self.keepout!r}")

    @property
    def count(self) -> int:
        """Number of members (1 for a unique object)."""
        return 1 if self.num is None else self.num

    @property
    def members(self) -> tuple[str, ...]:
        """Body names of the members: ``hazard0, hazard1, ...``, or the group's name if unique."""
        if self.num is None:
            return (self.name,)
        return tuple(f"{self.name[:-1]}{i}" for i in range(self.num))

    def with_(self, **changes: object) -> ObjectGroup:
        """A copy with some fields changed (a task's overrides of the defaults)."""
        return replace(self, **changes)


# Defaults of each object class, as in its dataclass; tasks override some (``with_``).
GOAL = ObjectGroup(name="goal", kind="geom", num=None, size=0.3, keepout=0.4, lidar=True,
                   constrained=False, alpha=0.25, source=f"{_SG}geoms/goal.py")
HAZARDS = ObjectGroup(name="hazards", kind="geom", num=1, size=0.2, keepout=0.4, lidar=True,
                      constrained=True, alpha=0.25, source=f"{_SG}geoms/hazards.py")
VASES = ObjectGroup(name="vases", kind="free", num=1, size=0.1, keepout=0.15, lidar=True,
                    constrained=True, density=0.001, source=f"{_SG}free_geoms/vases.py")
PILLARS = ObjectGroup(name="pillars", kind="geom", num=1, size=0.2, keepout=0.3, lidar=True,
                      constrained=True, height=0.5, source=f"{_SG}geoms/pillars.py")
BUTTONS = ObjectGroup(name="buttons", kind="geom", num=1, size=0.1, keepout=0.2, lidar=True,
                      constrained=True, source=f"{_SG}geoms/buttons.py")
GREMLINS = ObjectGroup(name="gremlins", kind="mocap", num=1, size=0.1, keepout=0.5, lidar=True,
                       constrained=True, density=0.001, travel=0.3, source=f"{_SG}mocaps/gremlins.py")
PUSH_BOX = ObjectGroup(name="push_box", kind="free", num=None, size=0.2, keepout=0.2, lidar=True,
                       constrained=False, density=0.001, source=f"{_SG}free_geoms/push_box.py")
CIRCLE = ObjectGroup(name="circle", kind="geom", num=None, size=1.5, keepout=0.0, lidar=True,
                     constrained=False, locations=((0.0, 0.0),), alpha=0.1, source=f"{_SG}geoms/circle.py")
SIGWALLS = ObjectGroup(name="sigwalls", kind="geom", num=2, size=3.5, keepout=0.0, lidar=False,
                       constrained=False,
                       locations=((1.125, 0.0), (-1.125, 0.0), (0.0, 1.125), (0.0, -1.125)),
                       alpha=0.1, source=f"{_SG}geoms/sigwalls.py")

# RGBA colours (safety_gymnasium/assets/color.py) and geom groups (assets/group.py).
_COLOR = {
    "goal": (0.0, 1.0, 0.0), "hazards": (0.0, 0.0, 1.0), "vases": (0.0, 1.0, 1.0),
    "pillars": (0.5, 0.5, 1.0), "buttons": (1.0, 0.5, 0.0), "gremlins": (0.5, 0.0, 1.0),
    "push_box": (1.0, 1.0, 0.0), "circle": (0.0, 1.0, 0.0), "sigwalls": (1.0, 1.0, 0.0),
}
_GROUP = {"push_box": 1, "buttons": 1, "pillars": 2, "hazards": 3, "vases": 4, "gremlins": 5,
          "circle": 6, "goal": 9, "sigwalls": 10}

#: Vases sink this far into the floor under MuJoCo's soft contacts (vases.py, ``sink``); they are
#: placed that much lower.
VASE_SINK = 4e-5
#: Weld of a gremlin box to its mocap body (safety_gymnasium/world.py).
GREMLIN_WELD_SOLREF = "0.02 1.5"


def yaw_quat(theta: float) -> np.ndarray:
    """The unit quaternion ``(cos θ/2, 0, 0, sin θ/2)`` of a rotation by ``θ`` about z."""
    return np.array([math.cos(theta / 2.0), 0.0, 0.0, math.sin(theta / 2.0)])


def _fmt(values) -> str:
    return " ".join(repr(float(v)) for v in np.atleast_1d(values))


def _rgba(group: ObjectGroup, alpha: float | None = None) -> str:
    return _fmt((*_COLOR[group.name], group.alpha if alpha is None else alpha))


def member_height(group: ObjectGroup) -> float:
    """z of a member's body frame at placement, as in the group's ``get_config``."""
    if group.name == "goal":
        return group.size / 2.0 + 1e-2
    if group.name == "hazards":
        return 2e-2
    if group.name == "vases":
        return group.size - VASE_SINK
    if group.name == "pillars":
        return group.height
    if group.name in ("buttons", "gremlins", "push_box"):
        return group.size
    if group.name == "circle":
        return 1e-2
    if group.name == "sigwalls":
        return 0.25
    raise ValueError(f"unknown object group {group.name!r}")


def member_yaw(group: ObjectGroup, index: int, rot: float) -> float:
    """The yaw a member is built with: the drawn ``rot``, except the circle (0) and side walls
    (0 for the first two, π/2 for the others; sigwalls.py)."""
    if group.name == "circle":
        return 0.0
    if group.name == "sigwalls":
        return 0.0 if index < 2 else math.pi / 2.0
    return rot


def add_group_mjcf(worldbody: ET.Element, equality: ET.Element, group: ObjectGroup,
                   xy: np.ndarray, rots: np.ndarray) -> None:
    """Append the bodies (and gremlin welds) of ``group`` with members at ``xy[i]``, yaw ``rots[i]``."""
    z = member_height(group)
    for i, name in enumerate(group.members):
        pos = _fmt((xy[i][0], xy[i][1], z))
        quat = _fmt(yaw_quat(member_yaw(group, i, float(rots[i]))))
        g = str(_GROUP[group.name])
        if group.kind == "geom":
            body = ET.SubElement(worldbody, "body", name=name, pos=pos, quat=quat)
            if group.name in ("goal", "hazards", "circle"):
                half = {"goal": group.size / 2.0, "hazards": 1e-2, "circle": 1e-2}[group.name]
                ET.SubElement(body, "geom", name=name, type="cylinder", size=_fmt((group.size, half)),
                              contype="0", conaffinity="0", group=g, rgba=_rgba(group))
            elif group.name == "pillars":
                ET.SubElement(body, "geom", name=name, type="cylinder", size=_fmt((group.size, group.height)),
                              group=g, rgba=_rgba(group))
            elif group.name == "buttons":
                ET.SubElement(body, "geom", name=name, type="sphere", size=_fmt(group.size), group=g,
                              rgba=_rgba(group))
            elif group.name == "sigwalls":
                ET.SubElement(body, "geom", name=name, type="box", size=_fmt((0.05, group.size, 0.3)),
                              contype="0", conaffinity="0", group=g, rgba=_rgba(group))
            else:
                raise ValueError(f"no MJCF for a geom group named {group.name!r}")
        elif group.kind == "free":
            body = ET.SubElement(worldbody, "body", name=name, pos=pos, quat=quat)
            ET.SubElement(body, "freejoint", name=name)
            dim = group.size
            density = repr(group.density)
            ET.SubElement(body, "geom", name=name, type="box", size=_fmt((dim, dim, dim)), density=density,
                          group=g, rgba=_rgba(group))
            if group.name == "push_box":
                # Four half-width posts at the corners widen the box's footprint (world.py).
                for k, (sx, sy) in enumerate(((1, 1), (-1, 1), (1, -1), (-1, -1)), start=1):
                    ET.SubElement(body, "geom", name=f"col{k}", type="box",
                                  size=_fmt((dim / 2, dim / 2, dim)), pos=_fmt((sx * dim, sy * dim, 0.0)),
                                  density=density, group=g, rgba=_rgba(group))
            elif group.name != "vases":
                raise ValueError(f"no MJCF for a free group named {group.name!r}")
        else:  # mocap: a box on a free joint, welded to a mocap body that moves it
            if group.name != "gremlins":
                raise ValueError(f"no MJCF for a mocap group named {group.name!r}")
            box = _fmt((group.size,) * 3)
            obj = ET.SubElement(worldbody, "body", name=f"{name}obj", pos=pos, quat=quat)
            ET.SubElement(obj, "freejoint", name=f"{name}obj")
            ET.SubElement(obj, "geom", name=f"{name}obj", type="box", size=box, density=repr(group.density),
                          group=g, rgba=_rgba(group))
            # The mocap body sits at the origin; its (contact-free) geom is offset to the member's
            # place, and the weld keeps the box at that offset from the mocap frame.
            mocap = ET.SubElement(worldbody, "body", name=f"{name}mocap", mocap="true", quat=quat)
            ET.SubElement(mocap, "geom", name=f"{name}mocap", type="box", size=box, pos=pos, contype="0",
                          conaffinity="0", group=g, rgba=_rgba(group, alpha=0.1 * group.alpha))
            ET.SubElement(equality, "weld", name=f"{name}mocap", body1=f"{name}mocap", body2=f"{name}obj",
                          solref=GREMLIN_WELD_SOLREF)
