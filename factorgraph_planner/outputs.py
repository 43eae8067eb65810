"""The files the commands write, so that a folder never says more than a run earned.

- `prepare_outputs` runs before any work: it refuses an output folder that is a file, that
  cannot be written, or an output that is also one of the run's inputs, and removes the
  outputs the run is about to write (its report first), so an interrupted or failed run
  leaves no earlier report beside its own files. It records them: `remove_run_outputs`
  takes away what an interrupted run had written (each command is one run: `begin_run`).
- `atomic_path` gives each file a temporary name in its folder and renames it into place
  when it is complete: an interrupted write leaves no partial file.
- `write_json` writes strict JSON (no `Infinity` or `NaN`, which standard parsers such as
  JavaScript's `JSON.parse` and jq reject): a non-finite number becomes null. Each
  command writes its report last.
"""

from __future__ import annotations

import json
import math
import os
import secrets
import sys
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path

from factorgraph_planner.errors import PlannerInputError


def prepare_outputs(folder: Path, outputs: Iterable[str], inputs: Iterable[Path] = (),
                    option: str = "--out") -> Path:
    """Check `folder` can take the run's `outputs` (file names in it) and clear them: made
    if missing; refused (the `option` named) if it is a file, is not writable, or if an
    output is one of `inputs`. Returns the folder."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise PlannerInputError(f"{folder} is a file, not a folder for the outputs", field=option)
    targets = [folder / name for name in outputs]
    given = {Path(p).resolve() for p in inputs}
    for path in targets:
        if path.resolve() in given:
            raise PlannerInputError(f"{path} is also an input of this run: it would be overwritten",
                                    field=option)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise PlannerInputError(f"cannot make the output folder {folder}: {exc.strerror}",
                                field=option) from None
    if not os.access(folder, os.W_OK):
        raise PlannerInputError(f"the output folder {folder} is not writable", field=option)
    for path in sorted(targets, key=lambda p: p.suffix != ".json"):  # the reports first
        path.unlink(missing_ok=True)
    _RUN_OUTPUTS.extend(targets)
    return folder


_RUN_OUTPUTS: list[Path] = []  # the current run's outputs, cleared by `prepare_outputs` first


def begin_run() -> None:
    """A new run (a command) begins: forget the outputs of any earlier one in this process."""
    _RUN_OUTPUTS.clear()


def remove_run_outputs() -> None:
    """Remove the files the current run was to write (each cleared before it began, so
    whatever is there now it wrote): an interrupted run leaves none."""
    for path in _RUN_OUTPUTS:
        path.unlink(missing_ok=True)
    _RUN_OUTPUTS.clear()


def prepare_output_file(path: Path, inputs: Iterable[Path] = (), option: str = "--out") -> Path:
    """`prepare_outputs` for a single output file `path`."""
    path = Path(path)
    if path.is_dir():
        raise PlannerInputError(f"{path} is a folder, not a file to write", field=option)
    prepare_outputs(path.parent, [path.name], inputs, option)
    return path


@contextmanager
def atomic_path(path: Path) -> Iterator[Path]:
    """A temporary path beside `path`, with its suffix (writers choose their format by it),
    renamed to `path` when the block completes and removed when it raises."""
    path = Path(path)
    tmp = _new_file(path.parent, f".{path.stem}.", f".tmp{path.suffix}")
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _new_file(folder: Path, prefix: str, suffix: str) -> str:
    """Create an empty file of a new random name in `folder` with the permissions of any
    file the user makes (0o666 less the umask; `tempfile.mkstemp`'s are 0o600, which the
    rename would keep) and return its path."""
    for _ in range(100):
        name = os.path.join(folder, f"{prefix}{secrets.token_hex(6)}{suffix}")
        try:
            os.close(os.open(name, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
        except FileExistsError:
            continue
        return name
    raise FileExistsError(f"no free temporary name in {folder}")


def strict(value):
    """`value` with numpy scalars and arrays made Python numbers and lists, non-finite
    floats made None, tuples lists, and any other leaf its str()."""
    if isinstance(value, dict):
        return {str(k): strict(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [strict(v) for v in value]
    np = sys.modules.get("numpy")  # without numpy loaded no value is one of its types
    if np is not None and isinstance(value, np.ndarray):
        return strict(value.tolist())
    if np is not None and isinstance(value, (np.floating, np.integer, np.bool_)):
        value = value.item()
    if isinstance(value, bool) or value is None or isinstance(value, (int, str)):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    return str(value)


def write_text(path: Path, text: str) -> Path:
    """Write `text` to `path` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return Path(path)


def write_json(path: Path, data) -> Path:
    """Write `data` (made `strict`) to `path` as indented JSON, atomically."""
    return write_text(path, json.dumps(strict(data), indent=2, allow_nan=False))
