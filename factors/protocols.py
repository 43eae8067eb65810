"""What the factor library needs from the outside world, as duck-typed protocols.

`factors` never imports `factorgraph_planner`; the planner hands it objects with these
methods. Frames: positions are in the robot's root frame; units metres and radians.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np


class BodyPointKinematics(Protocol):
    """Batched forward kinematics of points rigidly attached to the robot's joints."""

    n_joints: int

    def joint_frames(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(B, n) configurations -> root_R_joint (B, nj, 3, 3), root_p_joint (B, nj, 3), indexed
        by the joint ids the point methods take (the compiled sphere searches place their
        spheres from these)."""
        ...

    def point_positions(self, Q: np.ndarray, joint_ids: np.ndarray, local_points: np.ndarray) -> np.ndarray:
        """(B, n) configurations, S points (joint id, point in that joint's frame) -> (B, S, 3)."""
        ...

    def point_positions_at(
        self,
        Q: np.ndarray,
        joint_ids: np.ndarray,
        local_points: np.ndarray,
        pairs: tuple[np.ndarray, np.ndarray],
    ) -> np.ndarray:
        """Positions (P, 3) of point s at configuration b, for the (b, s) pairs only."""
        ...

    def point_jacobians(
        self,
        Q: np.ndarray,
        joint_ids: np.ndarray,
        local_points: np.ndarray,
        pairs: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Positions (B, S, 3) and d position / d q (B, S, 3, n), or only for the (b, s) pairs
        given, then shaped (P, 3) and (P, 3, n)."""
        ...

    def directional_jacobians(
        self,
        Q: np.ndarray,
        joint_ids: np.ndarray,
        local_points: np.ndarray,
        pairs: tuple[np.ndarray, np.ndarray],
        directions: np.ndarray,
        minus: np.ndarray | None = None,
        width: int | None = None,
        scale: float = 1.0,
    ) -> np.ndarray:
        """scale * u^T d c / d q (P, width >= n) for the (b, s) pairs and directions u (P, 3)
        (with `minus` (P,): of c_s - c_t, t = minus[m]); the hinge families' gradients."""
        ...


class DistanceField(Protocol):
    """Signed distance to the obstacles (metres; negative inside) and its gradient.

    A field may also offer `distance(points) -> (M,)`, used when no gradient is needed, and
    `tree_hinges(root_R_joint, root_p_joint, tree, epsilon)`: the spheres of an
    `obstacle.SphereTree` within epsilon at each configuration of the joint frames, as
    (b, s, epsilon + r_s - d, gradient of d (A, 3)) in the order of configurations, groups,
    sub-groups and spheres, or None where it cannot (the obstacle family then tests the
    tree level by level)."""

    def distance_and_gradient(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(M, 3) points in the root frame -> distances (M,), gradients (M, 3)."""
        ...


class InverseDynamics(Protocol):
    """Joint torques of the planned joints, tau = M(q) qdd + C(q, qd) qd + g(q) (N m, gravity
    included), and their derivatives, batched over configurations (scene joint order)."""

    n_joints: int
    torque_limit: np.ndarray  # (n,) N m

    def torques(self, Q: np.ndarray, V: np.ndarray, A: np.ndarray) -> np.ndarray:
        """(B, n) positions (rad), velocities (rad/s), accelerations (rad/s^2) -> (B, n) N m."""
        ...

    def torque_derivatives(self, Q: np.ndarray, V: np.ndarray, A: np.ndarray
                           ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """tau (B, n) and d tau / d q, d tau / d qd, d tau / d qdd (B, n, n) each (rows:
        torques, columns: joints)."""
        ...
