"""Inverse dynamics of the planned joints with pinocchio: torques and their analytic
derivatives (recursive Newton-Euler, `pin.rnea` and `pin.computeRNEADerivatives`).

The robot's reduced model holds the locked joints' bodies merged into their parents (the
torso carries the arms and the head) and the scene's payload; the root is fixed, gravity is
-9.81 m/s^2 along the root frame's z. Scene joint order in and out.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from factorgraph_planner.robot.model import Robot


class RobotDynamics:
    """Batched inverse dynamics of a `Robot` (implements `factors.protocols.InverseDynamics`):
    each configuration is one pinocchio call, on the robot's own model and a data of its own."""

    def __init__(self, robot: Robot):
        self.robot = robot
        self.model = robot.model
        self.data = robot.model.createData()
        self.n_joints = robot.nq
        self.torque_limit = robot.torque_limit.copy()
        self.joint_names = list(robot.joint_names)
        idx = robot._idx
        if self.model.nq != self.model.nv or not np.array_equal(np.sort(idx), np.arange(self.model.nv)):
            raise ValueError("inverse dynamics needs every joint of the reduced model planned, 1 dof each")
        self._idx = idx

    def _model_vectors(self, Q, V, A):
        """The rows of Q, V, A (B, n) in the model's joint order (contiguous rows)."""
        out = []
        for X in (Q, V, A):
            X = np.atleast_2d(X)
            Xm = np.empty(X.shape)
            Xm[:, self._idx] = X
            out.append(Xm)
        return zip(*out)

    def torques(self, Q: np.ndarray, V: np.ndarray, A: np.ndarray) -> np.ndarray:
        """Joint torques (B, n) N m at positions Q, velocities V and accelerations A (B, n)."""
        model, data = self.model, self.data
        out = np.array([pin.rnea(model, data, q, v, a) for q, v, a in self._model_vectors(Q, V, A)])
        return out.reshape(-1, self.n_joints)[:, self._idx]

    def joint_inertias(self, Q: np.ndarray) -> np.ndarray:
        """The inertia each joint moves alone (B, n) kg m^2 at positions Q (B, n): the
        diagonal of the joint-space mass matrix (`pin.crba`)."""
        model, data = self.model, self.data
        Q = np.atleast_2d(Q)
        out = np.empty(Q.shape)
        for b, (q, _, _) in enumerate(self._model_vectors(Q, Q, Q)):
            out[b] = np.diag(pin.crba(model, data, q))[self._idx]
        return out

    def torque_derivatives(self, Q: np.ndarray, V: np.ndarray, A: np.ndarray
                           ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """tau (B, n) and its analytic derivatives d tau/d q, d tau/d qd, d tau/d qdd
        (B, n, n) each (pinocchio fills only the upper triangle of the mass matrix; it is
        made symmetric here)."""
        B, n = len(np.atleast_2d(Q)), self.n_joints
        tau = np.empty((B, n))
        dq, dv, da = (np.empty((B, n, n)) for _ in range(3))
        sel = np.ix_(self._idx, self._idx)
        for b, (q, v, a) in enumerate(self._model_vectors(Q, V, A)):
            pin.computeRNEADerivatives(self.model, self.data, q, v, a)  # fills data.tau too
            tau[b] = self.data.tau[self._idx]
            M = np.triu(self.data.M)
            M = M + np.triu(M, 1).T
            dq[b], dv[b], da[b] = self.data.dtau_dq[sel], self.data.dtau_dv[sel], M[sel]
        return tau, dq, dv, da
