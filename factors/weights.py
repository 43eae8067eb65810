"""The factor families' default weights, by family name: the one table the families'
constructors and the planner's defaults read (weights multiply each family's squared
residual norm; the families' residuals are in their own units, so the weights are too).

`DEFAULT_WEIGHTS` are those of the constant-velocity prior; `PRIOR_WEIGHTS` gives what each
GP prior changes (the jerk prior's Qc has other units); `default_weights(prior)` is the two
together. The behaviour features are off (0) unless a scene or caller sets them; their
classes, built by hand, default to weight 1 (one unit of the learned scale).
"""

from __future__ import annotations

DEFAULT_WEIGHTS: dict[str, float] = {
    "gp_prior": 1.0,
    "start_state": 1e10,
    "goal_velocity": 1e4,
    "reach": 1e7,
    "obstacle": 1e5,
    "joint_limits": 1e5,
    "velocity_limits": 1e4,
    "acceleration_limits": 1e4,
    "torque_limits": 1e5,
    "self_collision": 1e5,
    # behaviour features (inverse planning learns them)
    "torso_velocity": 0.0,
    "hand_path": 0.0,
    "preferred_clearance": 0.0,
    "elbow_height": 0.0,
}

# The jerk prior's gp_prior 1000 gave the seed scene mean_sq_jerk 0.29 (27 at weight 1);
# against it the obstacle hinge needs 3e5 (at 1e5, 5 of 40 generated table scenes ended
# 0.5-0.7 cm inside the 1 cm clearance; at 1e6 the median mean_sq_jerk doubled), and
# goal_velocity 1e8 holds the last state at rest (at 1e4 the seed plan arrived at 0.23
# rad/s). Its self-collision stays at 1e5: at 3e5 the coarse spheres of the right hand and
# hip held the torso back from the seed target (1.3 cm short). The constant-velocity prior
# keeps the weights its plans were tuned with.
PRIOR_WEIGHTS: dict[str, dict[str, float]] = {
    "constant_velocity": {},
    "constant_acceleration": {
        "gp_prior": 1000.0, "obstacle": 3e5, "self_collision": 1e5, "goal_velocity": 1e8,
    },
}


def default_weights(prior: str) -> dict[str, float]:
    """Every family's default weight under the GP prior `prior` (a key of PRIOR_WEIGHTS)."""
    return DEFAULT_WEIGHTS | PRIOR_WEIGHTS[prior]
