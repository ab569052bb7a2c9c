"""Safety-Gymnasium's navigation tasks, implemented natively on Gymnasium and MuJoCo.

``Safety{Point,Car}{Goal,Push,Button,Circle}1-v0`` (registered by ``fpo_ref.deep.envs``). The facts
(robots, sensors, lidar, objects, placement, rewards, costs, episode lengths, physics step) are
Safety-Gymnasium's, each cited where it is used; the code and the MJCF are fpo-ref's own. The
world is compiled once per env and re-placed at every reset. See docs/environments.md for every
difference from Safety-Gymnasium.

Modules: ``robots`` (Point, Car), ``objects`` (object groups), ``mjcf`` (world XML), ``layout``
(placement sampler), ``lidar`` (pseudo-lidar), ``base`` (the env), ``tasks`` (the four tasks).
"""

from fpo_ref.deep.envs.navigation.base import CAMERAS, FRAME_SKIP, NavigationEnv
from fpo_ref.deep.envs.navigation.lidar import LIDAR_BINS, egocentric_xy, pseudo_lidar
from fpo_ref.deep.envs.navigation.robots import CAR, POINT, ROBOTS, RobotSpec
from fpo_ref.deep.envs.navigation.tasks import ButtonEnv, CircleEnv, GoalEnv, PushEnv, circle_reward

__all__ = [
    "CAMERAS",
    "CAR",
    "FRAME_SKIP",
    "LIDAR_BINS",
    "POINT",
    "ROBOTS",
    "ButtonEnv",
    "CircleEnv",
    "GoalEnv",
    "NavigationEnv",
    "PushEnv",
    "RobotSpec",
    "circle_reward",
    "egocentric_xy",
    "pseudo_lidar",
]
