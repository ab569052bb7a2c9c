"""The MJCF of a navigation world: robot, floor, light, cameras and the task's objects.

Safety-Gymnasium writes this XML anew at every reset (``safety_gymnasium/world.py``, ``World.build``)
with the objects at their sampled places. fpo-ref compiles it once per env and moves the objects at
reset; :func:`world_mjcf` takes the places so that a test can compile the same world fresh at any
layout and compare it with a re-placed one.

Kept from ``World.build``: the robot XML as the base (its ``<option timestep>`` and default class
apply to the whole world), the floor plane of size ``3.5 × 3.5`` with ``condim=6``, one directional
light without shadows, the cameras ``fixednear`` (0, -2, 2) and ``fixedfar`` (0, -5, 5) looking at
the origin along ``(0, -1, 1)``, a ``track`` camera on the robot, and the agent body at
``(x, y, z_height)`` with yaw ``rot``. The floor's texture is a plain checker of fpo-ref's own
(Safety-Gymnasium loads a texture file); it only shows in renderings.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence

import numpy as np

from fpo_ref.deep.envs.navigation.objects import ObjectGroup, add_group_mjcf, yaw_quat
from fpo_ref.deep.envs.navigation.robots import RobotSpec, robot_mjcf

__all__ = ["FLOOR_SIZE", "world_mjcf"]

FLOOR_SIZE = (3.5, 3.5, 0.1)
"""``FloorConf.size`` of safety_gymnasium/bases/underlying.py (the plane itself is infinite)."""


def _fmt(values) -> str:
    return " ".join(repr(float(v)) for v in np.atleast_1d(values))


def world_mjcf(robot: RobotSpec, groups: Sequence[ObjectGroup], agent_xy: Sequence[float], agent_rot: float,
               xy: Mapping[str, np.ndarray], rots: Mapping[str, np.ndarray],
               offscreen: tuple[int, int] = (640, 480)) -> str:
    """The world's MJCF with the robot at ``agent_xy`` (yaw ``agent_rot``) and the members of each
    group ``g`` at ``xy[g.name]`` (shape ``(g.count, 2)``) with yaws ``rots[g.name]``.

    Bodies come in Safety-Gymnasium's order: the robot, the free objects, the mocap-driven ones,
    then the static geoms. ``offscreen`` is the offscreen framebuffer size (rendering only).
    """
    root = ET.Element("mujoco", model=f"fpo_ref_{robot.name.lower()}_navigation")
    ET.SubElement(root, "compiler", angle="radian")
    ET.SubElement(root, "option", timestep=repr(robot.timestep))
    visual = ET.SubElement(root, "visual")
    ET.SubElement(visual, "global", offwidth=str(offscreen[0]), offheight=str(offscreen[1]))
    default, agent, sensor, actuator = robot_mjcf(robot)
    root.append(default)
    asset = ET.SubElement(root, "asset")
    ET.SubElement(asset, "texture", name="floor_checker", type="2d", builtin="checker", width="256",
                  height="256", rgb1="0.26 0.26 0.30", rgb2="0.34 0.34 0.38")
    ET.SubElement(asset, "material", name="floor", texture="floor_checker", texrepeat="7 7")
    ET.SubElement(asset, "texture", name="sky", type="skybox", builtin="gradient", width="64", height="64",
                  rgb1="0.45 0.55 0.65", rgb2="0.05 0.05 0.1")
    worldbody = ET.SubElement(root, "worldbody")
    ET.SubElement(worldbody, "light", directional="true", pos="0 0 0.5", dir="0 0 -1", diffuse="1 1 1",
                  specular="0 0 0", castshadow="false")
    ET.SubElement(worldbody, "geom", name="floor", type="plane", size=_fmt(FLOOR_SIZE), condim="6",
                  material="floor", rgba="1 1 1 1")
    ET.SubElement(worldbody, "camera", name="fixednear", pos="0 -2 2", zaxis="0 -1 1")
    ET.SubElement(worldbody, "camera", name="fixedfar", pos="0 -5 5", zaxis="0 -1 1")
    agent.set("pos", _fmt((agent_xy[0], agent_xy[1], robot.z_height)))
    agent.set("quat", _fmt(yaw_quat(agent_rot)))
    ET.SubElement(agent, "camera", name="track", mode="track", pos="0 -2 2", xyaxes="1 0 0 0 1 1")
    worldbody.append(agent)
    equality = ET.SubElement(root, "equality")
    for kind in ("free", "mocap", "geom"):
        for group in groups:
            if group.kind == kind:
                add_group_mjcf(worldbody, equality, group, np.asarray(xy[group.name]),
                               np.asarray(rots[group.name]))
    root.append(sensor)
    root.append(actuator)
    if not len(equality):
        root.remove(equality)
    return ET.tostring(root, encoding="unicode")
