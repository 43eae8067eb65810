"""factors: the factor library of factorgraph_planner, one module per family.

It depends only on gtsam, numpy and numba (compiled inner loops); kinematics and distance
fields come in through the protocols of `factors.protocols`.
"""

from factors.context import TrajectoryContext
from factors.custom import StateResidual
from factors.demo_prior import JointSpaceDemoPrior, TaskSpaceDemoPrior
from factors.elbow_height import ElbowHeight
from factors.family import FactorFamily, LinearFamily, RowJacobian, numerical_jacobian
from factors.gp_prior import GPPrior
from factors.graph import BatchEvaluator, GraphBuilder, build_graph
from factors.hand_path import HandPathLength
from factors.interval import IntervalFamily
from factors.limits import AccelerationLimits, JointLimits, VelocityLimits
from factors.obstacle import ObstacleClearance
from factors.reach import Reach
from factors.self_collision import SelfCollision
from factors.state_priors import GoalConfiguration, GoalVelocity, StartState
from factors.torque_limits import TorqueLimits
from factors.torso_velocity import TorsoVelocity

__all__ = [
    "AccelerationLimits",
    "BatchEvaluator",
    "ElbowHeight",
    "FactorFamily",
    "GPPrior",
    "GraphBuilder",
    "GoalConfiguration",
    "GoalVelocity",
    "HandPathLength",
    "IntervalFamily",
    "JointLimits",
    "JointSpaceDemoPrior",
    "LinearFamily",
    "ObstacleClearance",
    "Reach",
    "RowJacobian",
    "SelfCollision",
    "StartState",
    "StateResidual",
    "TaskSpaceDemoPrior",
    "TorqueLimits",
    "TorsoVelocity",
    "TrajectoryContext",
    "VelocityLimits",
    "build_graph",
    "numerical_jacobian",
]
