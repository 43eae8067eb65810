"""What a solve reports: `PlanReport`, typed, with a status, the check's failure codes beside
its sentences, and `as_dict()`, which is `report.json` (metres, radians, seconds)."""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from enum import StrEnum

from factorgraph_planner.geometry.world import CheckReport, Failure


class PlanStatus(StrEnum):
    """How a plan ended: verified, or the first thing the exact check found wrong (its
    `failures` list them all), or unreachable (no goal configuration within the target's
    tolerance was found, whatever else failed)."""

    VERIFIED = "verified"  # the exact check passed
    COLLISION = "collision"  # closer than the clearance to an obstacle, or through it
    SELF_COLLISION = "self_collision"
    JOINT_LIMITS = "joint_limits"
    VELOCITY_LIMITS = "velocity_limits"
    ACCELERATION_LIMITS = "acceleration_limits"
    TORQUE_LIMITS = "torque_limits"
    GOAL_NOT_REACHED = "goal_not_reached"  # the end is beyond the target's tolerance
    UNREACHABLE = "unreachable"  # failed, and no goal configuration tried is within the target tolerance
    FAILED = "failed"  # anything else: a start in collision, non-finite numbers, the solver gave up


# the status of a plan whose first failure is this (`PlanReport.status`)
STATUS_OF_FAILURE: dict[Failure, PlanStatus] = {
    Failure.CLEARANCE: PlanStatus.COLLISION,
    Failure.SELF_COLLISION: PlanStatus.SELF_COLLISION,
    Failure.JOINT_LIMIT: PlanStatus.JOINT_LIMITS,
    Failure.VELOCITY_LIMIT: PlanStatus.VELOCITY_LIMITS,
    Failure.ACCELERATION_LIMIT: PlanStatus.ACCELERATION_LIMITS,
    Failure.TORQUE_LIMIT: PlanStatus.TORQUE_LIMITS,
    Failure.TARGET: PlanStatus.GOAL_NOT_REACHED,
}


@dataclass
class PlanReport(Mapping):
    """A solve's figures and the exact check of its plan.

    Read its fields by name (`report.status`, `report.failures`, `report.solve_time_s`,
    `report.check.min_clearance_m`); `as_dict()` gives the JSON-ready dict of `report.json`,
    whose keys it also answers as a read-only mapping (`report["min_clearance_m"]`)."""

    check: CheckReport
    solve_time_s: float  # optimizing and interpolating (no model loading, no checking)
    verify_time_s: float  # the exact checks of every attempt
    iterations: int  # of every optimization of every attempt
    attempts: int  # the chosen attempt's number (1-based)
    initialization: str  # its label
    optimizer: str
    support_states: int
    steps: int  # of the dense output
    final_cost: float
    cost_by_family: dict[str, float]
    torso_excursion_rad: float | None  # None: the robot has no torso joints
    jerk_rms: float
    mean_sq_jerk: float  # (rad/s^3)^2
    prior: str
    goal_ik_error_m: float  # of the closest goal configuration found
    goal_ik_seeds: int  # how many seeds goal IK tried
    target_tolerance_m: float = field(repr=False, default=0.01)
    # `planning.collision_risk`'s delta and the uncertain obstacles' growth (None: deterministic)
    collision_risk: dict | None = field(repr=False, default=None)

    @property
    def status(self) -> PlanStatus:
        """VERIFIED when the exact check passed; UNREACHABLE when it failed and goal IK
        found nothing within the target tolerance; otherwise the status of the check's
        first failure (`STATUS_OF_FAILURE`), FAILED for the others."""
        if self.check.success:
            return PlanStatus.VERIFIED
        if self.goal_ik_error_m > self.target_tolerance_m:
            return PlanStatus.UNREACHABLE
        failures = self.check.failures
        return STATUS_OF_FAILURE.get(failures[0], PlanStatus.FAILED) if failures else PlanStatus.FAILED

    @property
    def success(self) -> bool:
        """True only when the exact check passed."""
        return self.check.success

    @property
    def failures(self) -> list[Failure]:
        """The check's failure codes, one per reason."""
        return list(self.check.failures)

    @property
    def reason(self) -> str | None:
        """Why the plan failed, in words (None when verified); an unreachable target says
        how close goal IK came and how many seeds it tried."""
        checked = "; ".join(self.check.reasons) if self.check.reasons else None
        if self.status is not PlanStatus.UNREACHABLE:
            return checked
        return (f"target unreachable: the closest IK solution of {self.goal_ik_seeds} seeds tried is "
                f"{self.goal_ik_error_m:.3f} m away; ") + (checked or "")

    def as_dict(self) -> dict:
        """The JSON-ready dict of `report.json`: the check's keys, the solve's, `status`."""
        return self.check.as_dict() | {
            "status": self.status.value,
            "reason": self.reason,
            "solve_time_s": self.solve_time_s,
            "verify_time_s": self.verify_time_s,
            "iterations": self.iterations,
            "attempts": self.attempts,
            "initialization": self.initialization,
            "optimizer": self.optimizer,
            "support_states": self.support_states,
            "steps": self.steps,
            "final_cost": self.final_cost,
            "cost_by_family": self.cost_by_family,
            "torso_excursion_rad": self.torso_excursion_rad,
            "jerk_rms": self.jerk_rms,
            "mean_sq_jerk": self.mean_sq_jerk,
            "prior": self.prior,
            "goal_ik_error_m": self.goal_ik_error_m,
            "goal_ik_seeds": self.goal_ik_seeds,
            "collision_risk": self.collision_risk,
        }

    def __getitem__(self, key: str):
        return self.as_dict()[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self.as_dict())

    def __len__(self) -> int:
        return len(self.as_dict())
