"""collidability: obstacle avoidance for redundant arms with the collidability measure.

Choi & Kim, "Obstacle Avoidance Control for Redundant Manipulators Using Collidability
Measure": the measure (Section 2), the dynamic redundancy controller with torque
saturation (Section 3) and the paper's comparison with the inverse minimum distance.
"""

from .errors import CollidabilityError
from .measures.collidability import pair_collidability
from .robot import Robot
from .state import RobotState

__version__ = "0.1.0"

__all__ = ["CollidabilityError", "Robot", "RobotState", "__version__", "pair_collidability"]
