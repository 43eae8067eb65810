"""The robot: its pinocchio model reduced to the planned joints (`model`), batched forward
kinematics and its compiled kernels (`kinematics`), the body spheres the factors use
(`spheres`), inverse kinematics (`ik`), inverse dynamics (`dynamics`) and the kinodynamic
check of a dense trajectory (`kinodynamic`). Root frame; metres, radians, seconds."""

from factorgraph_planner.robot.model import Robot

__all__ = ["Robot"]
