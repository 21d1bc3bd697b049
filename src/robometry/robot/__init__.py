"""Robot models: the immutable RobotModel, D-H conversions and the TOML loader."""

from robometry.robot.loader import builtin_robots, load_robot, save_robot
from robometry.robot.model import RobotModel

__all__ = ["RobotModel", "builtin_robots", "load_robot", "save_robot"]
