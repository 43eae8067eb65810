"""A dense joint trajectory (the planner's output) and its derived measures."""

from __future__ import annotations

import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from factorgraph_planner.errors import PlannerInputError
from factorgraph_planner.outputs import atomic_path


@dataclass(frozen=True)
class Trajectory:
    """t (N,) seconds, q (N, n) radians and qd (N, n) rad/s, joints in `joint_names` order;
    qdd (N, n) rad/s^2 where the plan's prior gives it (the constant-acceleration prior),
    else None (`accelerations` then differentiates qd)."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    joint_names: tuple[str, ...]
    qdd: np.ndarray | None = None

    def save(self, path: str | Path) -> Path:
        """Write `t`, `q`, `qd`, `qdd` (when known) and `joint_names` to an .npz file (the
        suffix added if missing, as numpy does), atomically; returns its path."""
        path = Path(path)
        path = path if path.suffix == ".npz" else path.with_name(path.name + ".npz")
        extra = {} if self.qdd is None else {"qdd": self.qdd}
        with atomic_path(path) as tmp:
            np.savez(tmp, t=self.t, q=self.q, qd=self.qd, joint_names=np.array(self.joint_names), **extra)
        return path

    def accelerations(self) -> np.ndarray:
        """qdd (N, n) rad/s^2: the plan's own, else central differences of qd."""
        if self.qdd is not None:
            return self.qdd
        if len(self.t) < 2:
            return np.zeros_like(self.qd)
        return np.gradient(self.qd, self.t, axis=0)

    @staticmethod
    def load(path: str | Path) -> Trajectory:
        """Read a trajectory .npz (as written by `save` or `fgplan plan`)."""
        path = Path(path)
        if not path.is_file():
            raise PlannerInputError("no such trajectory file", file=str(path))
        try:
            data = np.load(path)
            t, q, names = data["t"], data["q"], tuple(str(s) for s in data["joint_names"])
        except (KeyError, ValueError, OSError, IndexError, TypeError, zipfile.BadZipFile) as exc:
            raise PlannerInputError(f"not a trajectory file ({exc})", file=str(path)) from None
        if t.ndim != 1 or q.ndim != 2 or len(t) != len(q) or q.shape[1] != len(names) or len(t) < 2:
            raise PlannerInputError(f"inconsistent shapes t {t.shape}, q {q.shape}, {len(names)} joint names "
                                    "(at least 2 samples)", file=str(path))
        qd = data["qd"] if "qd" in data else None
        qdd = data["qdd"] if "qdd" in data else None
        for name, a in (("t", t), ("q", q), ("qd", qd), ("qdd", qdd)):
            if a is None:
                continue
            want = t.shape if name == "t" else q.shape
            if a.shape != want:
                raise PlannerInputError(f"has shape {a.shape}, expected {want}", file=str(path), field=name)
            if not np.issubdtype(a.dtype, np.number):
                raise PlannerInputError(f"holds {a.dtype}, not numbers", file=str(path), field=name)
            bad = ~np.isfinite(a.reshape(len(a), -1)).all(axis=1)
            if bad.any():
                raise PlannerInputError(f"non-finite values at {int(bad.sum())} samples, the first at "
                                        f"sample {int(np.argmax(bad))}", file=str(path), field=name)
        if not np.all(np.diff(t) > 0):
            k = int(np.argmax(np.diff(t) <= 0))
            raise PlannerInputError(f"time does not increase at sample {k + 1} ({t[k]} then {t[k + 1]} s)",
                                    file=str(path), field="t")
        return Trajectory(t, q, np.gradient(q, t, axis=0) if qd is None else qd, names, qdd)

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """q and qd (n,) at time t (s), linear between samples, held beyond the ends."""
        q = np.array([np.interp(t, self.t, self.q[:, j]) for j in range(self.q.shape[1])])
        qd = np.array([np.interp(t, self.t, self.qd[:, j]) for j in range(self.qd.shape[1])])
        return q, qd

    def jerk(self) -> np.ndarray:
        """Joint jerk (N - 3, n) in rad/s^3 by finite differences: six times the third
        divided difference of q over each four consecutive samples, which on evenly spaced
        samples is the third difference of q over dt^3, and stays a jerk where the steps
        differ (a replanned trajectory's first sample is the update's time, off the grid)."""
        if len(self.t) < 4:
            return np.zeros((0, self.q.shape[1]))
        dd = self.q
        for order in (1, 2, 3):  # divided differences f[t_k, ..., t_{k+order}]
            dd = np.diff(dd, axis=0) / (self.t[order:] - self.t[:-order])[:, None]
        return 6.0 * dd

    def jerk_rms(self) -> float:
        """RMS joint jerk (rad/s^3) by finite differences (`jerk`), a smoothness measure."""
        jerk = self.jerk()
        return float(np.sqrt(np.mean(jerk**2))) if len(jerk) else 0.0

    def mean_sq_jerk(self) -> float:
        """Mean over the samples of the sum over joints of the squared jerk (`jerk`),
        (rad/s^3)^2: on evenly spaced samples the third finite difference of q over dt^3,
        the smoothness figure users compare planners by."""
        jerk = self.jerk()
        return float(np.mean(np.sum(jerk**2, axis=1))) if len(jerk) else 0.0
