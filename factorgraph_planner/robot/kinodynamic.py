"""The kinodynamic part of a plan's verification: joint accelerations and torques of the
dense trajectory against the robot's limits, by finite differences of its positions (as an
outsider would measure them, whatever prior made the plan) and pinocchio's inverse
dynamics (`RobotDynamics`, gravity and the payload included)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from factorgraph_planner.robot.dynamics import RobotDynamics

LIMIT_TOLERANCE = 1e-3  # relative: a ratio up to 1 + this passes (finite-difference noise)


@dataclass(frozen=True)
class KinodynamicReport:
    """Peaks over the dense trajectory: |qdd| (rad/s^2), |qdd| / limit, |tau| / limit and
    which joint and time (s) it is at, with the peak torque (N m); `reasons` for each
    violated limit."""

    max_joint_acceleration: float
    acceleration_limit_ratio: float
    max_torque_ratio: float
    max_torque_joint: str
    max_torque_nm: float
    max_torque_time_s: float
    reasons: list[str] = field(default_factory=list)
    # a code per reason: "acceleration_limit" or "torque_limit"
    failures: list[str] = field(default_factory=list)

    def as_dict(self) -> dict:
        """JSON-ready dict (no reasons: the check report joins them)."""
        return {
            "max_joint_acceleration": self.max_joint_acceleration,
            "acceleration_limit_ratio": self.acceleration_limit_ratio,
            "max_torque_ratio": self.max_torque_ratio,
            "max_torque_joint": self.max_torque_joint,
            "max_torque_nm": self.max_torque_nm,
        }


def derivatives(t: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Velocities and accelerations (N, n) of samples q (N, n) at times t (N,) by second-order
    central differences (one-sided at the ends)."""
    if len(t) < 3:
        return np.zeros_like(q), np.zeros_like(q)
    qd = np.gradient(q, t, axis=0, edge_order=2)
    return qd, np.gradient(qd, t, axis=0, edge_order=2)


def check_kinodynamics(t: np.ndarray, q: np.ndarray, dynamics: RobotDynamics,
                       acceleration_limit: np.ndarray,
                       enforce_acceleration: bool = True) -> KinodynamicReport:
    """Accelerations and torques of the trajectory (t (N,) s, q (N, n) rad) against
    `acceleration_limit` (n,) rad/s^2 (a reason only with `enforce_acceleration`; the ratio
    is reported either way) and the dynamics' torque limits (N m)."""
    qd, qdd = derivatives(t, q)
    acc = np.abs(qdd)
    acc_ratio = float((acc / acceleration_limit).max()) if len(acc) else 0.0
    tau = dynamics.torques(q, qd, qdd)
    ratio = np.abs(tau) / dynamics.torque_limit
    k, j = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
    name = dynamics.joint_names[j]
    reasons, failures = [], []
    if enforce_acceleration and acc_ratio > 1 + LIMIT_TOLERANCE:
        failures.append("acceleration_limit")
        ja = int(np.argmax(acc.max(axis=0)))
        reasons.append(f"acceleration limit exceeded: {dynamics.joint_names[ja]} reaches "
                       f"{acc[:, ja].max():.2f} rad/s^2 ({acc_ratio:.2f} x the limit)")
    if ratio[k, j] > 1 + LIMIT_TOLERANCE:
        failures.append("torque_limit")
        reasons.append(f"torque limit exceeded: {name} needs {abs(tau[k, j]):.2f} N m at t = {t[k]:.2f} s, "
                       f"its limit is {dynamics.torque_limit[j]:.1f} N m ({ratio[k, j]:.2f} x)")
    return KinodynamicReport(float(acc.max()) if len(acc) else 0.0, acc_ratio, float(ratio[k, j]), name,
                             float(tau[k, j]), float(t[k]), reasons, failures)
