"""robometry: metrology of serial industrial robots.

ISO 9283:1998 pose tests, kinematic and joint-stiffness models, and the
sensitivity of the tests to model errors (see ../shared/DESIGN.md).
"""

from robometry.errors import RobometryError
from robometry.robot import RobotModel, builtin_robots, load_robot, save_robot

__version__ = "0.1.0"

__all__ = [
    "RobometryError",
    "RobotModel",
    "__version__",
    "builtin_robots",
    "load_robot",
    "save_robot",
]
