"""Reaching the grasp point: end-effector position minus the target (root frame, metres),
optionally the approach axis (a unit axis of the end-effector frame) aligned with a
desired direction, and the closing axis (another unit axis of that frame) along a desired
direction in either sense (the roll about the approach). A unary factor on the last
support state.
"""

from __future__ import annotations

import numpy as np

from factors.family import FactorFamily, RowJacobian
from factors.weights import DEFAULT_WEIGHTS


class Reach(FactorFamily):
    """r = p_ee(q_K) - target [; s (R_ee a - direction)] [; s (R_ee b x closing)], s the
    square root of `approach_weight` (a radian weighs as s metres); the cross product is
    zero with b along `closing` in either sense."""

    name = "reach"

    def __init__(
        self,
        kinematics,
        ee_joint: int,
        ee_point: np.ndarray,
        target,
        weight: float = DEFAULT_WEIGHTS["reach"],
        approach_axis=None,
        approach_direction=None,
        frame_rotation=None,
        approach_weight: float = 0.01,
        closing_axis=None,
        closing_direction=None,
    ):
        """`frame_rotation(Q) -> (R (B,3,3), Jw (B,3,n))` is needed with an approach or a
        closing axis."""
        super().__init__(weight)
        self.kin = kinematics
        self.ee_joint = np.array([ee_joint])
        self.ee_point = np.asarray(ee_point, float)[None]
        self.target = np.asarray(target, float)
        self.axis = None if approach_axis is None else np.asarray(approach_axis, float)
        self.direction = None if approach_direction is None else np.asarray(approach_direction, float)
        self.closing_axis = None if closing_axis is None else np.asarray(closing_axis, float)
        self.closing = None if closing_direction is None else np.asarray(closing_direction, float)
        self.frame_rotation = frame_rotation
        self.approach_scale = np.sqrt(approach_weight)

    def groups(self) -> np.ndarray:
        """The last support state."""
        return np.array([[self.ctx.n_states - 1]])

    def evaluate(self, X: np.ndarray, jacobian: bool = True):
        """Position (and approach) error (1, 3 or 6) and its Jacobian (1, m, d)."""
        n = self.ctx.n_joints
        q = X[-1:, :n]
        c, Jc = self.kin.point_jacobians(q, self.ee_joint, self.ee_point)
        closing = self.closing is not None
        m = 3 + 3 * (self.axis is not None) + 3 * closing
        r = np.empty((1, m))
        J = np.zeros((1, m, self.ctx.state_dim))
        r[0, :3] = c[0, 0] - self.target
        J[0, :3, :n] = Jc[0, 0]
        if m > 3:
            R, Jw = self.frame_rotation(q)
        row = 3
        if self.axis is not None:
            a = R[0] @ self.axis
            r[0, 3:6] = self.approach_scale * (a - self.direction)
            # d(R a)/dq = -[R a]_x Jw
            J[0, 3:6, :n] = -self.approach_scale * _skew(a) @ Jw[0]
            row = 6
        if closing:
            b = R[0] @ self.closing_axis
            r[0, row:] = self.approach_scale * np.cross(b, self.closing)
            # d(b x c)/dq = -[c]_x db/dq = [c]_x [b]_x Jw
            J[0, row:, :n] = self.approach_scale * _skew(self.closing) @ _skew(b) @ Jw[0]
        return r, (J if jacobian else None)

    def evaluate_rows(self, X: np.ndarray, jacobian: bool = True,
                      first: int = 0) -> tuple[np.ndarray, RowJacobian | None]:
        """The residual (1, m) and every row of its Jacobian, without a scan for zero rows
        (the hand's position Jacobian has none, and a zero row adds nothing to a model)."""
        r, J = self.evaluate(X, jacobian)
        if not jacobian:
            return r, None
        m = r.shape[1]
        return r, RowJacobian(np.zeros(m, np.int64), np.arange(m), J[0])


def _skew(v: np.ndarray) -> np.ndarray:
    """[v]_x, the matrix of the cross product v x ."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
