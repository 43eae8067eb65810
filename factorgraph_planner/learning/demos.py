"""Demonstrations of reaching: loaders for the shared datasets and for users' own files.

A `Demonstration` is a hand path: times t (N,) in seconds from its first sample and hand
positions (N, 3) in the robot's root frame (metres). Loaders reject malformed files with
the file and the line named.

Formats:
- haptic-stylus records (`icub_reach_demos/<height>/<subject>/recordN.txt`): 13 columns
  `t X_geom Y_geom Z_geom Fx Fy Fz mx my mz x_robot y_robot z_robot`; the hand is the last
  three;
- kinesthetic YARP logs of the real iCub (`icub_kinesthetic_demos/.../data.log`):
  `seq timestamp x y z ax ay az angle`;
- users' own: CSV with a header `t,x,y,z` (extra columns ignored) or NPZ with `t` (N,)
  and `hand` (N, 3).
"""

from __future__ import annotations

import csv
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from factorgraph_planner.errors import PlannerInputError


@dataclass(frozen=True)
class Demonstration:
    """One demonstrated hand path: t (N,) s from the first sample, hand (N, 3) m, root frame."""

    t: np.ndarray
    hand: np.ndarray
    source: str = ""
    subject: str = ""
    label: str = ""
    extra: dict = field(default_factory=dict, compare=False)

    def __len__(self) -> int:
        return len(self.t)

    @property
    def duration(self) -> float:
        """Seconds from the first to the last sample."""
        return float(self.t[-1] - self.t[0])


def _numeric_rows(path: Path, n_cols: int, what: str) -> np.ndarray:
    rows = []
    with path.open() as fh:
        for lineno, line in enumerate(fh, start=1):
            if not line.strip():
                continue
            parts = line.split()
            if len(parts) != n_cols:
                raise PlannerInputError(f"line {lineno}: {len(parts)} columns, a {what} has {n_cols}",
                                        file=str(path))
            try:
                values = [float(x) for x in parts]
            except ValueError:
                raise PlannerInputError(f"line {lineno}: not a number in {line.strip()[:60]!r}",
                                        file=str(path)) from None
            if not np.all(np.isfinite(values)):
                raise PlannerInputError(f"line {lineno}: NaN or infinite value", file=str(path))
            rows.append(values)
    if len(rows) < 2:
        raise PlannerInputError(f"a {what} needs at least 2 samples, found {len(rows)}", file=str(path))
    return np.asarray(rows)


def _checked(path: Path, t: np.ndarray, hand: np.ndarray, **kw) -> Demonstration:
    dt = np.diff(t)
    if np.any(dt <= 0):
        bad = int(np.argmax(dt <= 0)) + 2
        raise PlannerInputError(f"sample {bad}: time does not increase", file=str(path))
    return Demonstration(t - t[0], hand, source=str(path), **kw)


def load_haptic_record(path: str | Path, subject: str = "", label: str = "") -> Demonstration:
    """A haptic-stylus record (13 columns); the hand is columns 11-13 (root frame, m)."""
    path = Path(path)
    if not path.is_file():
        raise PlannerInputError("no such demonstration file", file=str(path))
    data = _numeric_rows(path, 13, "haptic record")
    return _checked(path, data[:, 0], data[:, 10:13], subject=subject, label=label)


def load_kinesthetic_log(path: str | Path, subject: str = "", label: str = "") -> Demonstration:
    """A YARP log of the real iCub's Cartesian state (9 columns): hand position and the
    axis-angle orientation (kept in `extra['axis_angle']`)."""
    path = Path(path)
    if not path.is_file():
        raise PlannerInputError("no such demonstration file", file=str(path))
    data = _numeric_rows(path, 9, "YARP state log")
    demo = _checked(path, data[:, 1], data[:, 2:5], subject=subject, label=label)
    demo.extra["axis_angle"] = data[:, 5:9]
    return demo


def load_user_demo(path: str | Path, subject: str = "", label: str = "") -> Demonstration:
    """A user's demonstration: CSV with header t,x,y,z or NPZ with `t` and `hand`."""
    path = Path(path)
    if not path.is_file():
        raise PlannerInputError("no such demonstration file", file=str(path))
    if path.suffix == ".npz":
        try:
            data = np.load(path)
            t, hand = np.asarray(data["t"], float), np.asarray(data["hand"], float)
        except (KeyError, ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:
            raise PlannerInputError(f"not an .npz with arrays 't' and 'hand' ({exc})",
                                    file=str(path)) from None
        if hand.ndim != 2 or hand.shape != (len(t), 3):
            raise PlannerInputError(f"'hand' must be ({len(t)}, 3), got {hand.shape}", file=str(path))
        if not (np.isfinite(t).all() and np.isfinite(hand).all()):
            raise PlannerInputError("NaN or infinite values", file=str(path))
        return _checked(path, t, hand, subject=subject, label=label)
    with path.open(newline="") as fh:
        reader = csv.DictReader(fh)
        missing = {"t", "x", "y", "z"} - set(reader.fieldnames or [])
        if missing:
            raise PlannerInputError(f"line 1: the header lacks {sorted(missing)}", file=str(path))
        rows = []
        for lineno, row in enumerate(reader, start=2):
            try:
                rows.append([float(row[c]) for c in ("t", "x", "y", "z")])
            except (TypeError, ValueError):
                raise PlannerInputError(f"line {lineno}: not a number", file=str(path)) from None
    data = np.asarray(rows)
    if len(data) < 2 or not np.isfinite(data).all():
        raise PlannerInputError("needs at least 2 finite samples", file=str(path))
    return _checked(path, data[:, 0], data[:, 1:4], subject=subject, label=label)


def load_demos(path: str | Path) -> list[Demonstration]:
    """Every demonstration under `path` (a file or a folder), by format: recordN.txt,
    data.log, *.csv, *.npz. The label is the grandparent folder (the target height); the
    subject is the record's folder up to its first '_' (`oriane_bas` -> `oriane`)."""
    path = Path(path)
    if path.is_file():
        files = [path]
    elif path.is_dir():
        files = sorted(p for p in path.rglob("*") if p.is_file() and (
            (p.name.startswith("record") and p.suffix == ".txt") or p.name == "data.log"
            or p.suffix in (".csv", ".npz")))
    else:
        raise PlannerInputError("no such demonstration file or folder", file=str(path))
    demos = []
    for f in files:
        subject, label = f.parent.name.split("_")[0], f.parent.parent.name
        if f.name == "data.log":
            demos.append(load_kinesthetic_log(f, subject=subject, label=label))
        elif f.suffix == ".txt":
            demos.append(load_haptic_record(f, subject=subject, label=label))
        else:
            demos.append(load_user_demo(f, subject=subject, label=label))
    if not demos:
        raise PlannerInputError("no demonstration files found", file=str(path))
    return demos
