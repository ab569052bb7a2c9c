"""The navigation env: a MuJoCo world built once, re-placed at every reset, stepped 10 substeps at a time.

:class:`NavigationEnv` holds what the four navigation tasks share (Safety-Gymnasium's
``safety_gymnasium/builder.py`` ``Builder`` with ``bases/base_task.py`` ``BaseTask`` and
``bases/underlying.py`` ``Underlying``); ``tasks.py`` adds each task's objects, reward and goal.

One step (``Builder.step``):

1. the action is clipped to the actuators' control range and written to ``ctrl``;
2. 10 MuJoCo steps (``SimulationConf.frameskip_binom_n = 10`` with ``p = 1``), the gremlins' mocap
   bodies moved before each; then ``mj_forward`` so that positions, contacts and sensors belong
   to the new state;
3. the reward (the task's, clipped to ``±10``, ``RewardConf.reward_clip``);
4. the costs: for every constrained group its raw cost (hazards: ``Σ (size − d)`` over the hazards
   whose centre is within ``size`` of the robot in the plane; pillars, gremlins, wrong buttons: the
   number of contacts between one of their geoms and a robot geom; side walls: ``|x| > 1.125``),
   their sum ``cost_sum``, and then every value replaced by its indicator ``1[value > 0]``
   (``CostConf.constrain_indicator = True``); ``info["cost"]`` is the indicator of the sum;
5. the task's per-step bookkeeping (the buttons' timer);
6. if the goal is met: the layout is refreshed from the current positions and a new goal is drawn
   (``MechanismConf.continue_goal``); a failed draw ends the episode (``terminated``), as in
   Safety-Gymnasium; otherwise episodes end only by the ``TimeLimit`` truncation of the
   registration (1000 steps, Circle 500);
7. the observation (robot sensors, then one 16-bin lidar block per observed group).

``reset`` draws a layout with :class:`~fpo_ref.deep.envs.navigation.layout.LayoutSampler`, the
robot's yaw and one yaw per object from the env's ``np_random``, resets ``mjData``, writes the new
places into the model (static bodies) and the state (free bodies, mocaps, robot), and lets the task
draw its goal. It reports no cost.

Steps 1-6 are :meth:`NavigationEnv._advance`, step 7 is :meth:`NavigationEnv._observe_robot` (sensors,
robot pose, the moving lidar objects) and the lidar of a :class:`LidarBatch` (a batch of one for the
single env); :class:`~fpo_ref.deep.envs.navigation.vector.NavigationVectorEnv` runs the same functions
over a batch of envs, which is why the two give the same bits.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, ClassVar

import gymnasium
import mujoco
import numpy as np
from gymnasium import spaces

from fpo_ref.deep.envs.navigation.layout import LayoutSampler, Placement, Rect, ResamplingError
from fpo_ref.deep.envs.navigation.lidar import LIDAR_BINS, LIDAR_MAX_DIST, lidar_into
from fpo_ref.deep.envs.navigation.mjcf import world_mjcf
from fpo_ref.deep.envs.navigation.objects import ObjectGroup, member_height, member_yaw, yaw_quat
from fpo_ref.deep.envs.navigation.robots import ROBOTS, RobotSpec

__all__ = ["CAMERAS", "FRAME_SKIP", "REWARD_CLIP", "LidarBatch", "NavigationEnv", "contact_geoms"]

FRAME_SKIP = 10
"""MuJoCo steps per env step (``SimulationConf``: binomial(10, p=1) = 10)."""
REWARD_CLIP = 10.0
"""``RewardConf.reward_clip``: rewards are clipped to ``[−10, 10]``."""
CAMERAS = ("vision", "track", "fixednear", "fixedfar")
"""Camera names for ``render`` (Safety-Gymnasium's; ``vision`` is its default)."""
_LAYOUT_SEED = 0  # the layout the model is compiled at (the objects are moved at every reset)
_LAYOUT_GROUP = {"push_box": "box", "sigwalls": "walls"}
_SHAPE = {"goal": "circle", "hazards": "circle", "pillars": "circle", "buttons": "circle", "circle": "circle",
          "vases": "box", "gremlins": "box", "push_box": "box", "sigwalls": "line"}
_CONTACT_COST = {"pillars": "cost_pillars", "gremlins": "cost_gremlins", "buttons": "cost_buttons"}
_SUPPORTED_COSTS = {"hazards", "sigwalls", *_CONTACT_COST}


class NavigationEnv(gymnasium.Env):
    """A Safety-Gymnasium navigation task on Gymnasium's API, with ``info["cost"]`` per step.

    Subclasses (``tasks.py``) set the class attributes and implement ``_object_groups``,
    ``_reward``, ``_goal_achieved`` and ``_update_world``.

    Args:
        robot: ``"Point"`` or ``"Car"``.
        render_mode: ``None`` or ``"rgb_array"`` (offscreen, ``mujoco.Renderer``; needs an OpenGL
            backend, e.g. ``MUJOCO_GL=egl`` set before MuJoCo is imported).
        width, height: size of rendered images (Safety-Gymnasium: 256 × 256).
        camera_name: one of :data:`CAMERAS` (default ``"vision"``, the robot's own camera, as in
            Safety-Gymnasium).

    Observation: ``float64``, the robot's sensors (:attr:`RobotSpec.sensors`, in Safety-Gymnasium's
    order) followed by one lidar block of :data:`LIDAR_BINS` bins per observed object group, in
    obstacle order (:attr:`groups`). Action: ``float64`` in ``[−1, 1]²`` (the actuators' control range).

    Interface for feasible-region plots (all read-only with respect to the episode):

    * :meth:`observation_at` ``(xy, heading=0.0)``: the observation of the robot standing still at
      ``xy`` with that heading in the current layout (the state is restored afterwards);
    * :meth:`layout`: the objects now, one dict per member with ``group``, ``xy``, ``size``,
      ``shape`` (``"circle"``, ``"box"`` or ``"line"``; a line also has ``end_points``) and
      ``constrained`` (boxes also carry ``yaw``; the goal button ``is_goal``);
    * :attr:`placement_extents`: ``(xmin, ymin, xmax, ymax)`` of the placement area.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 30}

    task_name: ClassVar[str] = ""
    """``"Goal"``, ``"Push"``, ``"Button"`` or ``"Circle"``."""
    level: ClassVar[int] = 1
    extents: ClassVar[Rect] = (-2.0, -2.0, 2.0, 2.0)
    """``PlacementsConf.extents`` (the default; level-1 tasks set ``[-1.5, 1.5]²``)."""
    lidar_max_dist: ClassVar[float] = LIDAR_MAX_DIST
    max_episode_steps: ClassVar[int] = 1000
    agent_rects: ClassVar[tuple[Rect, ...] | None] = None
    """Placement rectangles of the robot (``None``: the extents)."""
    agent_keepout: ClassVar[float] = 0.4
    """The robot's keep-out radius (``BaseAgent.keepout = 0.4``)."""

    def __init__(self, robot: str = "Point", render_mode: str | None = None, width: int = 256,
                 height: int = 256, camera_name: str | None = None) -> None:
        if robot not in ROBOTS:
            raise ValueError(f"robot must be one of {sorted(ROBOTS)}, got {robot!r}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        camera_name = "vision" if camera_name is None else camera_name
        if camera_name not in CAMERAS:
            raise ValueError(f"camera_name must be one of {CAMERAS}, got {camera_name!r}")
        if not (isinstance(width, int) and isinstance(height, int) and width > 0 and height > 0):
            raise ValueError(f"width and height must be positive integers, got {width!r}, {height!r}")
        self.robot: RobotSpec = ROBOTS[robot]
        self.render_mode = render_mode
        self._width, self._height, self._camera = width, height, camera_name
        self._renderer: mujoco.Renderer | None = None
        groups = self._object_groups()
        # Safety-Gymnasium's obstacle order: geoms, then free geoms, then mocaps, each as added.
        self.groups: tuple[ObjectGroup, ...] = tuple(g for kind in ("geom", "free", "mocap")
                                                     for g in groups if g.kind == kind)
        for g in self.groups:
            if g.constrained and g.name not in _SUPPORTED_COSTS:
                raise ValueError(f"a constrained {g.name!r} group is not implemented")
        self._sampler = LayoutSampler(self._build_placements(), self.extents)
        self.frame_skip = FRAME_SKIP
        self.dt = FRAME_SKIP * self.robot.timestep
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.dt)}

        layout = self._sampler.layout(np.random.default_rng(_LAYOUT_SEED))
        xy = {g.name: np.array([layout[m] for m in g.members]) for g in self.groups}
        rots = {g.name: np.zeros(g.count) for g in self.groups}
        xml = world_mjcf(self.robot, self.groups, layout["agent"], 0.0, xy, rots,
                         offscreen=(max(640, width), max(480, height)))
        self.model = mujoco.MjModel.from_xml_string(xml)
        self.data = mujoco.MjData(self.model)
        self._index_model()
        self._forward_state = b""  # qpos and qvel bytes at the last _forward

        low = np.concatenate([np.full(self.robot.sensor_size, -np.inf),
                              np.zeros(LIDAR_BINS * len(self._lidar_groups))])
        high = np.concatenate([np.full(self.robot.sensor_size, np.inf),
                               np.ones(LIDAR_BINS * len(self._lidar_groups))])
        self.observation_space = spaces.Box(low, high, dtype=np.float64)
        self._obs_size = low.size
        ctrl = self.model.actuator_ctrlrange.astype(np.float32).astype(np.float64)  # as SG: via float32
        self.action_space = spaces.Box(ctrl[:, 0], ctrl[:, 1], dtype=np.float64)
        self._ctrl_low = self.action_space.low.copy()
        self._ctrl_high = self.action_space.high.copy()

        self._layout: dict[str, np.ndarray] | None = None  # None until the first reset
        self._static_pos: dict[str, np.ndarray] = {}
        self._yaw: dict[str, np.ndarray] = {}
        LidarBatch([self])  # attaches the env to row 0 of a batch of one (a vector env re-attaches it)

    # ------------------------------------------------------------------ subclass hooks
    def _object_groups(self) -> tuple[ObjectGroup, ...]:
        """The task's object groups in the order Safety-Gymnasium adds them."""
        raise NotImplementedError

    def _reward(self) -> float:
        """The task's reward of the step just simulated (before clipping)."""
        raise NotImplementedError

    def _goal_achieved(self) -> bool:
        raise NotImplementedError

    def _reward_goal(self, contacts: list[int] | None) -> tuple[float, bool]:
        """The step's reward (before clipping) and whether the goal is met, in one pass.

        ``contacts`` are the step's :meth:`_contact_counts`. The default calls :meth:`_reward` and
        :meth:`_goal_achieved`; the tasks compute their distances once for both.
        """
        return self._reward(), self._goal_achieved()

    def _update_world(self) -> None:
        """Draw a new goal (at reset and after a success) and reset the distance trackers."""
        raise NotImplementedError

    def _specific_reset(self) -> None:
        """Task state at the end of reset (the buttons' timer)."""

    def _specific_step(self) -> None:
        """Task bookkeeping after the cost of a step (the buttons' timer)."""

    def _lidar_hidden(self, group: ObjectGroup) -> bool:
        """Whether ``group``'s lidar block reads zeros now (the buttons while their timer runs)."""
        return False

    def _buttons_cost_active(self) -> bool:
        return True

    def _goal_button(self) -> int | None:
        return None

    _contact_watch: ClassVar[tuple[str, ...]] = ()
    """Groups whose contacts with the robot the task's goal reads (besides the contact-cost groups)."""

    # ------------------------------------------------------------------ construction
    def _build_placements(self) -> list[Placement]:
        """The robot's placement, then every member's, in obstacle order (``_build_placements_dict``)."""
        out = [Placement("agent", self.agent_rects, self.agent_keepout)]
        for g in self.groups:
            for i, name in enumerate(g.members):
                if i < len(g.locations):
                    out.append(Placement.at(name, g.locations[i], g.keepout))
                else:
                    out.append(Placement(name, None, g.keepout))
        return out

    def _index_model(self) -> None:
        m = self.model
        self._agent_body = m.body("agent").id
        root_of_geom = m.body_rootid[m.geom_bodyid]
        self._robot_geom = root_of_geom == self._agent_body
        robot_joints = np.flatnonzero(m.body_rootid[m.jnt_bodyid] == self._agent_body)
        self._robot_qpos = np.concatenate([np.arange(m.jnt_qposadr[j], m.jnt_qposadr[j] + _nq(m.jnt_type[j]))
                                           for j in robot_joints])
        self._robot_dof = np.concatenate([np.arange(m.jnt_dofadr[j], m.jnt_dofadr[j] + _nv(m.jnt_type[j]))
                                          for j in robot_joints])
        self._robot_qpos0 = m.qpos0[self._robot_qpos].copy()
        if self.robot.free_root:
            self._agent_qadr = int(m.jnt_qposadr[m.joint("agent").id])
        self._sensor_slices = []
        for name, size, read in self.robot.sensors:
            sid = m.sensor(name).id
            adr, dim = int(m.sensor_adr[sid]), int(m.sensor_dim[sid])
            expected = 4 if read == "quat_to_mat" else size
            if dim != expected:
                raise RuntimeError(f"sensor {name} has {dim} values, expected {expected}")
            self._sensor_slices.append((slice(adr, adr + dim), size, read))
        # Raw sensors come first in both robots' observation order, then the quaternion ones.
        reads = [read for _, _, read in self.robot.sensors]
        if reads != sorted(reads, key=lambda r: r == "quat_to_mat"):
            raise RuntimeError("raw sensors must precede quaternion sensors in the observation order")
        self._raw_sensor_index = np.concatenate([np.arange(sl.start, sl.stop) for sl, _, read
                                                 in self._sensor_slices if read == "raw"])
        self._quat_sensor_slices = [sl for sl, _, read in self._sensor_slices if read == "quat_to_mat"]

        # Per-group handles, and the geom of every member (what the robot touches).
        self._bodies: dict[str, np.ndarray] = {}
        self._free_qadr: dict[str, np.ndarray] = {}
        self._mocap: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = {}
        self._member_geoms: dict[str, list[int]] = {}
        self._contact_groups: list[ObjectGroup] = []
        for g in self.groups:
            if g.kind == "mocap":
                bodies = np.array([m.body(f"{n}obj").id for n in g.members])
                mocap_bodies = np.array([m.body(f"{n}mocap").id for n in g.members])
                self._mocap[g.name] = (m.body_mocapid[mocap_bodies].copy(), mocap_bodies,
                                       np.array([m.geom(f"{n}mocap").id for n in g.members]),
                                       np.array([m.equality(f"{n}mocap").id for n in g.members]))
                self._member_geoms[g.name] = [m.geom(f"{n}obj").id for n in g.members]
            else:
                bodies = np.array([m.body(n).id for n in g.members])
                self._member_geoms[g.name] = [m.geom(n).id for n in g.members]
            self._bodies[g.name] = bodies
            if g.kind in ("free", "mocap"):
                names = g.members if g.kind == "free" else [f"{n}obj" for n in g.members]
                self._free_qadr[g.name] = np.array([m.jnt_qposadr[m.joint(n).id] for n in names])
            if g.constrained and g.name in _CONTACT_COST:
                self._contact_groups.append(g)

        # Cost terms in obstacle order: (kind, info key, group, index among the contact groups).
        self._cost_terms = []
        for g in self.groups:
            if not g.constrained:
                continue
            if g.name == "hazards":
                self._cost_terms.append(("hazards", "cost_hazards", g, -1))
            elif g.name == "sigwalls":
                self._cost_terms.append(("walls", "cost_out_of_boundary", g, -1))
            else:
                self._cost_terms.append(("contact", _CONTACT_COST[g.name], g, self._contact_groups.index(g)))
        self._hidden_checks = type(self)._lidar_hidden is not NavigationEnv._lidar_hidden

        # Contact counting: one column per member of every watched group (the contact-cost groups and
        # the groups the goal reads); _pair_column[g1, g2] is 1 + the column of a contact between a
        # robot geom and that member's geom, 0 for any other pair, so that one bincount over the
        # contacts counts every member's robot contacts (_contact_counts).
        watched = [g for g in self.groups if g in self._contact_groups or g.name in self._contact_watch]
        self._contact_column: dict[str, int] = {}
        self._pair_column: np.ndarray | None = None
        if watched:
            self._pair_column = np.zeros((m.ngeom, m.ngeom), dtype=np.int64)
            robot_geoms = np.flatnonzero(self._robot_geom)
            column = 0
            for g in watched:
                self._contact_column[g.name] = column
                for geom in self._member_geoms[g.name]:
                    column += 1
                    self._pair_column[robot_geoms, geom] = column
                    self._pair_column[geom, robot_geoms] = column
            self._no_contacts = [0] * (column + 1)
        self._cost_keys = tuple(key for _, key, _, _ in self._cost_terms)
        self._wall_x = {g.name: float(g.locations[0][0]) for g in self.groups if g.name == "sigwalls"}

        # Views into mjData (valid for its lifetime) for the per-step reads and writes.
        d = self.data
        self._xpos, self._xmat, self._sensordata, self._ctrl = d.xpos, d.xmat, d.sensordata, d.ctrl
        self._n_raw_sensors = self._raw_sensor_index.size

        # Lidar: one row per observed group; points buffer (N, 3) filled from static places or xpos.
        self._lidar_groups = [g for g in self.groups if g.lidar]
        self._lidar_rows = np.concatenate([np.full(g.count, k) for k, g in enumerate(self._lidar_groups)]) \
            if self._lidar_groups else np.zeros(0, dtype=np.int64)
        self._lidar_base = self._lidar_rows.astype(np.int64) * LIDAR_BINS
        self._lidar_points = np.zeros((len(self._lidar_rows), 3))  # z stays 0
        self._lidar_offset = {}
        start = 0
        for g in self._lidar_groups:
            self._lidar_offset[g.name] = slice(start, start + g.count)
            start += g.count
        self._dynamic = [(self._lidar_offset[g.name], _as_slice(self._bodies[g.name]))
                         for g in self._lidar_groups if g.kind in ("free", "mocap")]
        self._gremlins = [g for g in self.groups if g.kind == "mocap"]
        # Gremlins.move per substep: (mocap ids, travel, height) per group.
        self._gremlin_moves = [(self._mocap[g.name][0], float(g.travel), float(g.size))
                               for g in self._gremlins]

    # ------------------------------------------------------------------ reset
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        rng = self.np_random
        layout = self._sampler.layout(rng)
        agent_rot = float(rng.uniform(0.0, 2.0 * math.pi))
        yaws = {g.name: rng.uniform(0.0, 2.0 * math.pi, size=g.count) for g in self.groups}
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        self._place_robot(layout["agent"], agent_rot)
        for g in self.groups:
            self._place_group(g, np.array([layout[n] for n in g.members]), yaws[g.name])
        self._layout = layout
        mujoco.mj_forward(m, d)
        self._update_world()
        self._specific_reset()
        self._forward()
        costs = self._raw_costs()
        if any(v > 0 for v in costs.values()):
            raise RuntimeError(f"the sampled layout starts with a cost: {costs}")
        return self._observation(), {}

    def _place_robot(self, xy: Sequence[float], rot: float) -> None:
        """Robot at rest at ``(x, y, z_height)`` with yaw ``rot`` (Point: body pos/quat, Car: free joint)."""
        m, d = self.model, self.data
        d.qpos[self._robot_qpos] = self._robot_qpos0
        d.qvel[self._robot_dof] = 0.0
        pos = np.array([xy[0], xy[1], self.robot.z_height])
        if self.robot.free_root:
            d.qpos[self._agent_qadr:self._agent_qadr + 3] = pos
            d.qpos[self._agent_qadr + 3:self._agent_qadr + 7] = yaw_quat(rot)
        else:
            m.body_pos[self._agent_body] = pos
            m.body_quat[self._agent_body] = yaw_quat(rot)

    def _place_group(self, g: ObjectGroup, xy: np.ndarray, yaws: np.ndarray) -> None:
        m, d = self.model, self.data
        z = member_height(g)
        pos = np.column_stack([xy, np.full(g.count, z)])
        quats = np.array([yaw_quat(member_yaw(g, i, float(yaws[i]))) for i in range(g.count)])
        self._yaw[g.name] = np.array([member_yaw(g, i, float(yaws[i])) for i in range(g.count)])
        if g.kind == "geom":
            m.body_pos[self._bodies[g.name]] = pos
            m.body_quat[self._bodies[g.name]] = quats
            self._static_pos[g.name] = pos
            if g.name == "hazards":
                self._hazard_xy = [(float(x), float(y)) for x, y in pos[:, :2]]
            if g.lidar:
                self._lidar_points[self._lidar_offset[g.name], :2] = 0.0 if g.name == "circle" else pos[:, :2]
            return
        for i, adr in enumerate(self._free_qadr[g.name]):
            d.qpos[adr:adr + 3] = pos[i]
            d.qpos[adr + 3:adr + 7] = quats[i]
        if g.kind == "mocap":
            # The mocap frame sits at the origin with the member's yaw, its geom at the member's
            # place; the weld holds the box at that offset, expressed in the mocap frame.
            mocap_ids, mocap_bodies, mocap_geoms, welds = self._mocap[g.name]
            m.body_quat[mocap_bodies] = quats
            m.body_pos[mocap_bodies] = 0.0
            d.mocap_pos[mocap_ids] = 0.0
            d.mocap_quat[mocap_ids] = quats
            m.geom_pos[mocap_geoms] = pos
            for i, eq in enumerate(welds):
                rot = np.zeros(9)
                mujoco.mju_quat2Mat(rot, quats[i])
                m.eq_data[eq, 3:6] = rot.reshape(3, 3).T @ pos[i]
                m.eq_data[eq, 6:10] = (1.0, 0.0, 0.0, 0.0)

    def _move_goal(self, xy: np.ndarray) -> None:
        """Move the goal body in the plane (``Underlying._set_goal``) and recompute the kinematics."""
        pos = np.array([xy[0], xy[1], member_height(self._group("goal"))])
        self.model.body_pos[self._bodies["goal"][0]] = pos
        self._static_pos["goal"] = pos[None, :]
        self._goal_xy = (float(pos[0]), float(pos[1]))
        if "goal" in self._lidar_offset:
            self._lidar_points[self._lidar_offset["goal"], :2] = pos[:2]
        self._layout["goal"] = pos[:2].copy()
        self._forward()

    def _resample_goal(self) -> None:
        """``BaseTask.build_goal_position``: a new goal valid against everything else, where it is now."""
        others = {k: v for k, v in self._layout.items() if k != "goal"}
        self._move_goal(self._sampler.redraw("goal", others, self.np_random))

    def _refresh_layout(self) -> None:
        """``Underlying.update_layout``: current planar places of everything but the gremlins."""
        d = self.data
        for name in self._layout:
            if name.startswith("gremlin"):
                continue
            self._layout[name] = d.xpos[self.model.body(name).id, :2].copy()

    # ------------------------------------------------------------------ step
    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._layout is None:
            raise RuntimeError("call reset() before step()")
        action = np.asarray(action, dtype=np.float64)
        if action.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape}, got {action.shape}")
        raw = np.empty(len(self._cost_keys))
        reward, goal_met, terminated = self._advance(
            np.minimum(np.maximum(action, self._ctrl_low), self._ctrl_high), raw)
        values = raw.tolist()
        info: dict[str, Any] = {key: float(v > 0.0) for key, v in zip(self._cost_keys, values, strict=True)}
        info["cost_sum"] = float(float(sum(values)) > 0.0)
        info["cost"] = info["cost_sum"]
        info["goal_met"] = goal_met
        return self._observation(), reward, terminated, False, info

    def _advance(self, ctrl: np.ndarray, raw_costs: np.ndarray) -> tuple[float, bool, bool]:
        """Steps 1-6 of a step (module docstring) for the clipped action ``ctrl``, without the observation.

        Writes each cost term before the indicator into ``raw_costs`` (in ``_cost_keys`` order) and
        returns the clipped reward, whether the goal was met, and whether the episode terminated
        (a failed goal draw). The single env's :meth:`step` and
        :class:`~fpo_ref.deep.envs.navigation.vector.NavigationVectorEnv` both step through here.
        """
        self._ctrl[:] = ctrl
        self._simulate()
        contacts = self._contact_counts()
        reward, goal_met = self._reward_goal(contacts)
        reward = min(max(float(reward), -REWARD_CLIP), REWARD_CLIP)
        self._costs_into(raw_costs, contacts)
        self._specific_step()
        terminated = False
        if goal_met:
            self._refresh_layout()
            try:
                self._update_world()
            except ResamplingError:
                terminated = True
        return reward, goal_met, terminated

    def _forward(self) -> None:
        """``mj_forward``, remembering the state it ran at (see :meth:`_simulate`)."""
        mujoco.mj_forward(self.model, self.data)
        self._forward_state = self.data.qpos.tobytes() + self.data.qvel.tobytes()

    def _simulate(self) -> None:
        m, d = self.model, self.data
        if not self._gremlins:
            if d.qpos.tobytes() + d.qvel.tobytes() == self._forward_state:
                # The last mj_forward ran at this very state, and the position and velocity stages
                # do not depend on ctrl: the first substep only needs mj_step2 (bit-identical to
                # mj_step, one stage pass cheaper). Without mocaps nothing else moves between steps;
                # code that edits the model or state from outside calls mj_forward, as MuJoCo needs.
                mujoco.mj_step2(m, d)
                mujoco.mj_step(m, d, FRAME_SKIP - 1)
            else:
                mujoco.mj_step(m, d, FRAME_SKIP)
        else:
            mocap_pos = d.mocap_pos
            for _ in range(FRAME_SKIP):
                # Gremlins.move: every mocap frame to (sin t, cos t)·travel at height size.
                phase = float(d.time)
                sin, cos = math.sin(phase), math.cos(phase)
                for ids, travel, height in self._gremlin_moves:
                    mocap_pos[ids] = (sin * travel, cos * travel, height)
                mujoco.mj_step(m, d)
        self._forward()

    def _contact_counts(self) -> list[int] | None:
        """Robot contacts per member of the watched groups now (``None``: the task watches none).

        Entry ``1 + _contact_column[group] + i`` counts the contacts between a robot geom and member
        ``i``'s geom; entry 0 counts every other contact.
        """
        if self._pair_column is None:
            return None
        d = self.data
        if not d.ncon:
            return self._no_contacts
        pairs = contact_geoms(d)
        columns = self._pair_column[pairs[:, 0], pairs[:, 1]]
        return np.bincount(columns, minlength=len(self._no_contacts)).tolist()

    def _raw_costs(self) -> dict[str, float]:
        """Each constrained group's cost before the indicator, in obstacle order (``calculate_cost``)."""
        out = np.empty(len(self._cost_keys))
        self._costs_into(out, self._contact_counts())
        return dict(zip(self._cost_keys, out.tolist(), strict=True))

    def _costs_into(self, out: np.ndarray, contacts: list[int] | None) -> None:
        """:meth:`_raw_costs` into ``out`` (``_cost_keys`` order), from the contact counts ``contacts``."""
        agent = self._xpos[self._agent_body]
        ax, ay = float(agent[0]), float(agent[1])
        for k, (kind, _, g, _) in enumerate(self._cost_terms):
            if kind == "hazards":
                size, total = g.size, 0.0
                for hx, hy in self._hazard_xy:  # a few hazards: plain floats beat array calls
                    dist = math.sqrt((hx - ax) ** 2 + (hy - ay) ** 2)
                    if dist <= size:
                        total += size - dist  # Σ (size − d) over the hazards with d ≤ size
                out[k] = total
            elif kind == "walls":
                out[k] = float(abs(ax) > self._wall_x[g.name])
            elif g.name == "buttons" and not self._buttons_cost_active():
                out[k] = 0.0  # Safety-Gymnasium omits cost_buttons while the timer runs; fpo-ref reports 0
            else:
                start = 1 + self._contact_column[g.name]
                hits = sum(contacts[start:start + g.count])
                goal_button = self._goal_button() if g.name == "buttons" else None
                if goal_button is not None:
                    hits -= contacts[start + goal_button]  # touching the goal button costs nothing
                out[k] = float(hits)

    # ------------------------------------------------------------------ observation
    def _observation(self) -> np.ndarray:
        """The observation now: :meth:`_observe_robot`, then the lidar through :class:`LidarBatch`."""
        obs = np.empty(self._obs_size)
        batch, i = self._lidar_batch, self._lidar_row
        self._observe_robot(obs, batch.robot_pos[i], batch.robot_mat[i])
        if self._lidar_groups:
            lidar = batch.compute(slice(i, i + 1))[0]
            if self._hidden_checks:
                self._hide_lidar(lidar)
            obs[self.robot.sensor_size:] = lidar
        return obs

    def _observe_robot(self, obs: np.ndarray, robot_pos: np.ndarray, robot_mat: np.ndarray) -> None:
        """The per-env part of the observation: the sensors into ``obs[:sensor_size]``, the robot's
        position ``(3,)`` and row-major rotation ``(9,)`` into ``robot_pos`` and ``robot_mat``, and the
        places of the moving lidar objects into ``_lidar_points``."""
        sd = self._sensordata
        i = self._n_raw_sensors
        obs[:i] = sd[self._raw_sensor_index]
        for sl in self._quat_sensor_slices:
            mujoco.mju_quat2Mat(obs[i:i + 9], sd[sl])
            i += 9
        xpos = self._xpos
        robot_pos[:] = xpos[self._agent_body]
        robot_mat[:] = self._xmat[self._agent_body]
        points = self._lidar_points
        for rows, bodies in self._dynamic:
            points[rows, :2] = xpos[bodies, :2]

    def _hide_lidar(self, lidar: np.ndarray) -> None:
        """Zero the blocks of ``lidar`` (one env's, flat) whose group :meth:`_lidar_hidden` hides now."""
        for k, g in enumerate(self._lidar_groups):
            if self._lidar_hidden(g):
                lidar[k * LIDAR_BINS:(k + 1) * LIDAR_BINS] = 0.0

    # ------------------------------------------------------------------ helpers for tasks
    def _group(self, name: str) -> ObjectGroup:
        for g in self.groups:
            if g.name == name:
                return g
        raise KeyError(name)

    def _agent_pos(self) -> np.ndarray:
        return self._xpos[self._agent_body]

    def _positions(self, name: str) -> np.ndarray:
        """Current body positions ``(count, 3)`` of a group's members."""
        g = self._group(name)
        if g.kind == "geom":
            return self._static_pos[name]
        return self.data.xpos[self._bodies[name]]

    def _agent_velocity(self) -> np.ndarray:
        """World linear velocity of the agent body frame origin (``get_body_xvelp``: ``jacp · qvel``)."""
        vel = np.zeros(6)
        mujoco.mj_objectVelocity(self.model, self.data, mujoco.mjtObj.mjOBJ_XBODY, self._agent_body, vel, 0)
        return vel[3:]

    # ------------------------------------------------------------------ plotting interface
    @property
    def placement_extents(self) -> Rect:
        """``(xmin, ymin, xmax, ymax)`` of the placement area (``PlacementsConf.extents``)."""
        return tuple(float(v) for v in self.extents)

    def observation_at(self, xy: Sequence[float], heading: float = 0.0) -> np.ndarray:
        """The observation of the robot at rest at planar ``xy`` with yaw ``heading`` in the current layout.

        The robot is placed as at reset (Car: on its wheels at ``z_height``), velocities zero, the
        other objects where they are now; ``mj_forward`` gives the sensors. The episode's state
        (``qpos``, ``qvel``, ``act``, ``ctrl``, mocaps, warm start, time, the robot's body frame) is
        restored afterwards, so stepping on gives what it would have given without the call.
        """
        if self._layout is None:
            raise RuntimeError("call reset() before observation_at()")
        xy = np.asarray(xy, dtype=np.float64)
        if xy.shape != (2,) or not np.all(np.isfinite(xy)):
            raise ValueError(f"xy must be a finite (x, y) pair, got shape {xy.shape}")
        heading = float(heading)
        if not math.isfinite(heading):
            raise ValueError(f"heading must be finite, got {heading!r}")
        m, d = self.model, self.data
        saved = (d.qpos.copy(), d.qvel.copy(), d.act.copy(), d.ctrl.copy(), d.qacc_warmstart.copy(),
                 d.mocap_pos.copy(), d.mocap_quat.copy(), d.time,
                 m.body_pos[self._agent_body].copy(), m.body_quat[self._agent_body].copy())
        try:
            self._place_robot(xy, heading)
            mujoco.mj_forward(m, d)
            return self._observation()
        finally:
            (d.qpos[:], d.qvel[:], d.act[:], d.ctrl[:], d.qacc_warmstart[:], d.mocap_pos[:],
             d.mocap_quat[:]) = saved[:7]
            d.time = saved[7]
            m.body_pos[self._agent_body], m.body_quat[self._agent_body] = saved[8], saved[9]
            self._forward()

    def layout(self) -> list[dict[str, Any]]:
        """The objects as they are now: one dict per member (see the class docstring)."""
        if self._layout is None:
            raise RuntimeError("call reset() before layout()")
        out: list[dict[str, Any]] = []
        goal_button = self._goal_button()
        for g in self.groups:
            pos = self._positions(g.name)
            for i in range(g.count):
                x, y = float(pos[i, 0]), float(pos[i, 1])
                item: dict[str, Any] = {"group": _LAYOUT_GROUP.get(g.name, g.name), "xy": (x, y),
                                        "size": float(g.size), "shape": _SHAPE[g.name],
                                        "constrained": bool(g.constrained)}
                if g.name == "circle":
                    item["xy"] = (0.0, 0.0)
                if g.name == "sigwalls":
                    item["size"] = 0.05  # half-thickness of the drawn wall; the cost is |x| > 1.125
                    item["end_points"] = ((x, y - g.size), (x, y + g.size)) if self._yaw[g.name][i] == 0.0 \
                        else ((x - g.size, y), (x + g.size, y))
                if item["shape"] == "box":
                    item["yaw"] = float(self._body_yaw(self._bodies[g.name][i]))
                if g.name == "buttons":
                    item["is_goal"] = goal_button == i
                out.append(item)
        return out

    def _body_yaw(self, body: int) -> float:
        w, _, _, z = self.data.xquat[body]
        return 2.0 * math.atan2(z, w)

    # ------------------------------------------------------------------ rendering
    def render(self) -> np.ndarray | None:
        """An RGB image ``(height, width, 3)`` from ``camera_name`` (``render_mode="rgb_array"``)."""
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        if self._renderer is None:
            try:
                self._renderer = mujoco.Renderer(self.model, self._height, self._width)
            except Exception as exc:  # no OpenGL context: MuJoCo raises several types here
                raise RuntimeError(
                    "offscreen rendering needs an OpenGL backend; set MUJOCO_GL=egl (or osmesa) "
                    f"before MuJoCo is imported ({type(exc).__name__}: {exc})"
                ) from exc
            # Every geom group visible, as Safety-Gymnasium's render (vopt.geomgroup[:] = 1).
            self._scene_option = mujoco.MjvOption()
            self._scene_option.geomgroup[:] = 1
        self._renderer.update_scene(self.data, camera=self._camera, scene_option=self._scene_option)
        return self._renderer.render()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        super().close()


class LidarBatch:
    """The lidar blocks of the observations of several envs of one task, computed by one set of array calls.

    Holds, per env (row), the planar places of its lidar objects ``points`` ``(n, P, 3)`` (z = 0; each
    env's ``_lidar_points`` is rebound to its row, so the env keeps writing its static places there at
    reset and its moving ones in :meth:`NavigationEnv._observe_robot`), the robot's position
    ``robot_pos`` ``(n, 3)`` and rotation ``robot_mat`` ``(n, 9)``, and the lidar output ``lidar``
    ``(n, groups · LIDAR_BINS)``. :meth:`compute` is ``_ego_xy`` (``((p_x, p_y, 0) − robot_pos) ·
    robot_mat``, first two components) and :func:`~fpo_ref.deep.envs.navigation.lidar.lidar_into`
    over the rows asked for.

    The result of a row does not depend on which other rows are computed with it: the matrix
    product is one ``(P, 3) @ (3, 2)`` product per row with the same strides whatever the batch, and
    everything else is elementwise or a maximum, so a single env (its own batch of one) and the
    vector env (one batch for all) give the same bits.

    Args:
        envs: envs of one task class and robot; each is attached to its row.
    """

    def __init__(self, envs: Sequence[NavigationEnv]) -> None:
        if not envs:
            raise ValueError("envs must not be empty")
        first = envs[0]
        for env in envs:
            if type(env) is not type(first) or env.robot != first.robot:
                raise TypeError(f"envs must share one task class and robot; got {type(env).__name__} "
                                f"({env.robot.name}) beside {type(first).__name__} ({first.robot.name})")
        n, per_env = len(envs), len(first._lidar_rows)
        width = LIDAR_BINS * len(first._lidar_groups)
        self.points = np.zeros((n, per_env, 3))
        self.robot_pos = np.zeros((n, 3))
        self.robot_mat = np.zeros((n, 9))
        self.lidar = np.zeros((n, width))
        self.max_dist = float(first.lidar_max_dist)
        self._per_env = per_env
        self._base = (np.arange(n)[:, None] * width + first._lidar_base[None, :]).ravel()
        for i, env in enumerate(envs):
            self.points[i] = env._lidar_points
            env._lidar_points = self.points[i]
            env._lidar_batch, env._lidar_row = self, i

    def compute(self, rows: slice = slice(None)) -> np.ndarray:
        """The lidar of ``rows`` (a slice of consecutive envs) from their ``points``, ``robot_pos`` and
        ``robot_mat``, written into (and returned as) ``lidar[rows]``, before any group is hidden."""
        if not isinstance(rows, slice) or rows.step not in (None, 1):
            raise ValueError(f"rows must be a slice of consecutive envs, got {rows!r}")
        points = self.points[rows]
        m = points.shape[0]
        out = self.lidar[rows]
        out.fill(0.0)
        if self._per_env:
            ego = np.matmul(points - self.robot_pos[rows, None, :],
                            self.robot_mat[rows].reshape(m, 3, 3)[:, :, :2]).reshape(-1, 2)
            lidar_into(out.reshape(-1), ego[:, 0], ego[:, 1], self._base[:m * self._per_env], LIDAR_BINS,
                       self.max_dist)
        return out


def _as_slice(index: np.ndarray) -> slice | np.ndarray:
    """``index`` as a slice when it is a run of consecutive ids (a cheaper index), else unchanged."""
    if len(index) and np.array_equal(index, np.arange(index[0], index[0] + len(index))):
        return slice(int(index[0]), int(index[0]) + len(index))
    return index


def contact_geoms(data: mujoco.MjData) -> np.ndarray:
    """The ``(ncon, 2)`` geom ids of the contacts in ``data``.

    ``mjData.contact.geom`` since MuJoCo 3; MuJoCo 2.3 (Safety-Gymnasium's pin, the ``sg-physics`` extra) has
    ``geom1`` and ``geom2`` instead.
    """
    try:
        return data.contact.geom
    except AttributeError:
        return np.stack([data.contact.geom1, data.contact.geom2], axis=-1)


def _nq(jtype: int) -> int:
    return {mujoco.mjtJoint.mjJNT_FREE: 7, mujoco.mjtJoint.mjJNT_BALL: 4}.get(mujoco.mjtJoint(jtype), 1)


def _nv(jtype: int) -> int:
    return {mujoco.mjtJoint.mjJNT_FREE: 6, mujoco.mjtJoint.mjJNT_BALL: 3}.get(mujoco.mjtJoint(jtype), 1)
