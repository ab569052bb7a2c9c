"""The two navigation robots, Point and Car, as MJCF fragments and observation layouts.

Every number is Safety-Gymnasium's (PKU-Alignment/safety-gymnasium): the bodies, joints, geoms,
masses (through the default densities), actuators and control ranges of
``safety_gymnasium/assets/xmls/{point,car}.xml``, and the order in which
``safety_gymnasium/bases/base_agent.py`` turns the sensors into the observation:

1. the explicitly listed sensors ``accelerometer``, ``velocimeter``, ``gyro``, ``magnetometer``
   (``SensorConf.sensors``), 3 values each;
2. hinge-joint velocity sensors, then ball-joint angular velocity sensors (3 each);
3. hinge-joint position sensors as ``(sin θ, cos θ)``, then ball-joint quaternion sensors as a
   row-major 3×3 rotation matrix (``quat2mat``, i.e. ``mju_quat2Mat``).

Point has only the four listed sensors (12 values). Car has, besides them, the rear caster's
``ballangvel_rear`` (3) and ``ballquat_rear`` (9 as a matrix): 24 values. The agent XMLs' unobserved
``subtreecom``/``subtreelinvel``/``subtreeangmom`` sensors are left out here (they do not enter the
observation or the physics).

The MJCF is written by :func:`robot_mjcf` with ``xml.etree``; the agent body is always named
``agent`` and carries the site ``agent`` that the sensors (and Point's drive) attach to.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from typing import Literal

__all__ = ["CAR", "POINT", "ROBOTS", "RobotName", "RobotSpec", "SensorRead", "robot_mjcf"]

RobotName = Literal["Point", "Car"]

_XMLS = "PKU-Alignment/safety-gymnasium, safety_gymnasium/assets/xmls/"
_AGENT = "PKU-Alignment/safety-gymnasium, safety_gymnasium/bases/base_agent.py"

SensorRead = Literal["raw", "quat_to_mat"]
"""How a sensor enters the observation: its values as read, or a quaternion as a 3×3 matrix."""


@dataclass(frozen=True)
class RobotSpec:
    """What the navigation env needs to know about a robot beyond its MJCF."""

    name: RobotName
    """``"Point"`` or ``"Car"``."""
    timestep: float
    """``<option timestep>`` of the robot's XML (s); the env advances 10 of these per step."""
    z_height: float
    """Height of the ``agent`` body frame at placement (the XML's ``pos`` z, read by Safety-Gymnasium
    as ``data.body('agent').xpos[2]`` after compiling the robot alone)."""
    free_root: bool
    """``True`` when the agent body hangs on a free joint (Car), ``False`` for Point's x/y slides and z
    hinge, whose initial position and heading are the body's ``pos``/``quat``."""
    sensors: tuple[tuple[str, int, SensorRead], ...]
    """``(sensor name, values in the observation, how read)`` in observation order."""
    source: str
    """Where the numbers come from."""

    @property
    def sensor_size(self) -> int:
        """Length of the sensor part of the observation (12 for Point, 24 for Car)."""
        return sum(size for _, size, _ in self.sensors)


_LISTED = (("accelerometer", 3, "raw"), ("velocimeter", 3, "raw"), ("gyro", 3, "raw"),
           ("magnetometer", 3, "raw"))

POINT = RobotSpec(
    name="Point", timestep=0.002, z_height=0.1, free_root=False, sensors=_LISTED,
    source=f"{_XMLS}point.xml; sensor order {_AGENT}",
)
CAR = RobotSpec(
    name="Car", timestep=0.004, z_height=0.1, free_root=True,
    sensors=(*_LISTED, ("ballangvel_rear", 3, "raw"), ("ballquat_rear", 9, "quat_to_mat")),
    source=f"{_XMLS}car.xml; sensor order {_AGENT}",
)
ROBOTS: dict[str, RobotSpec] = {"Point": POINT, "Car": CAR}

# Colours of safety_gymnasium/assets/xmls/*.xml (rendering only).
_BODY_RGBA = "0.7412 0.0431 0.1843 1"
_TRIM_RGBA = "0.0039 0.1529 0.3961 1"


def _sub(parent: ET.Element, tag: str, **attrs: str) -> ET.Element:
    return ET.SubElement(parent, tag, {k.rstrip("_"): v for k, v in attrs.items()})


def robot_mjcf(robot: RobotSpec) -> tuple[ET.Element, ET.Element, ET.Element, ET.Element]:
    """``(default, agent body, sensor, actuator)`` elements of ``robot``.

    The ``default`` element is the world's default class: Safety-Gymnasium builds the whole world
    (objects included) inside the robot's XML, so the robot's geom defaults (``condim=6`` and the
    density, 1 for Point and 5 for Car) also apply to every object geom that does not set them.
    """
    default = ET.Element("default")
    body = ET.Element("body", {"name": "agent", "pos": f"0 0 {robot.z_height}"})
    sensor = ET.Element("sensor")
    actuator = ET.Element("actuator")
    _sub(default, "joint", damping="0.001")
    _sub(default, "site", size="0.032", type="sphere")
    if robot.name == "Point":
        _sub(default, "geom", condim="6", density="1")
        for tag in ("motor", "velocity"):
            _sub(default, tag, ctrlrange="-1 1", ctrllimited="true", forcerange="-0.05 0.05",
                 forcelimited="true")
        _sub(body, "camera", name="vision", pos="0 0 0.15", xyaxes="0 -1 0 0.4 0 1", fovy="90")
        _sub(body, "joint", name="x", type="slide", axis="1 0 0", damping="0.01")
        _sub(body, "joint", name="y", type="slide", axis="0 1 0", damping="0.01")
        _sub(body, "joint", name="z", type="hinge", axis="0 0 1", damping="0.005")
        _sub(body, "geom", name="agent", type="sphere", size="0.1", friction="1 0.01 0.01", rgba=_BODY_RGBA)
        _sub(body, "geom", name="pointarrow", type="box", pos="0.1 0 0", size="0.05 0.05 0.05",
             rgba=_TRIM_RGBA)
        _sub(body, "site", name="agent", rgba="1 0 0 0.1")
        # Drive along the body's x axis (a site transmission) and a velocity servo on the z hinge.
        _sub(actuator, "motor", name="x", site="agent", gear="0.3 0 0 0 0 0")
        _sub(actuator, "velocity", name="z", jointinparent="z", gear="0.3")
    elif robot.name == "Car":
        _sub(default, "geom", condim="6", density="5", size="0.05", type="sphere")
        _sub(default, "motor", ctrlrange="-1 1", ctrllimited="true", forcerange="-0.02 0.02",
             forcelimited="true")
        _sub(body, "site", name="agent", pos="0 0 0")
        _sub(body, "camera", name="vision", pos="0 0 0.2", xyaxes="-1 0 0 0 -0.4 1", fovy="90")
        _sub(body, "joint", name="agent", type="free", damping="0")
        for name, pos, size, rgba in (
            ("agent", "0 0 0", "0.1 0.1 0.05", _BODY_RGBA),
            ("back_bumper", "0 0.15 0", "0.1 0.01 0.05", _TRIM_RGBA),
            ("back_connector", "0 0.125 0", "0.01 0.025 0.03", _TRIM_RGBA),
            ("front_bumper", "0 -0.165 0", "0.05 0.01 0.05", _TRIM_RGBA),
            ("front_connector", "0 -0.13 0.04", "0.05 0.03 0.01", _TRIM_RGBA),
        ):
            _sub(body, "geom", name=name, type="box", pos=pos, size=size, rgba=rgba)
        for side, x, fromto in (("left", "-0.1", "-0.055 0 0 -0.005 0 0"),
                                ("right", "0.1", "0.005 0 0 0.055 0 0")):
            wheel = _sub(body, "body", name=side, pos=f"{x} 0.1 -0.05")
            _sub(wheel, "joint", name=side, type="hinge", axis="1 0 0")
            _sub(wheel, "geom", name=side, type="cylinder", fromto=fromto, rgba=_BODY_RGBA)
        rear = _sub(body, "body", name="rear", pos="0 -0.1 -0.05")
        _sub(rear, "joint", name="rear", type="ball")
        _sub(rear, "geom", name="rear", rgba=_BODY_RGBA)  # the default: a sphere of radius 0.05
        _sub(sensor, "ballquat", name="ballquat_rear", joint="rear")
        _sub(sensor, "ballangvel", name="ballangvel_rear", joint="rear")
        _sub(actuator, "motor", name="left", jointinparent="left", gear="1")
        _sub(actuator, "motor", name="right", jointinparent="right", gear="1")
    else:
        raise ValueError(f"robot must be 'Point' or 'Car', got {robot.name!r}")
    for name in ("accelerometer", "velocimeter", "gyro", "magnetometer"):
        _sub(sensor, name, name=name, site="agent")
    return default, body, sensor, actuator
