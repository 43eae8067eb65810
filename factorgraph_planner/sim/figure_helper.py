"""Figures drawn in a helper process while the command plans (`FigureDrawer`).

A fresh process spends about a second on its first figures before drawing anything of
them: importing matplotlib (0.4-0.8 s) and its first draw (fonts, the artists' caches). On
two cores that can happen beside the plan: `FigureDrawer(helper=True)` starts
`python -m factorgraph_planner.sim.figure_helper` at once; the helper imports matplotlib,
draws a throwaway figure (`figures.warm_up`), then draws each job it is sent (a picklable
description, `figure_jobs.LimitsFigure` or `ClearanceFigure`, drawn by `figures.draw`) and
answers with the path or the error. `fgplan plan` and `fgplan demo` use one; a process
that has already drawn (a test session, a notebook) gains nothing and draws in itself
(`helper=False`, the default).

The helper runs in its own session (a Ctrl-C at the terminal reaches only the command),
writes every file through `outputs.atomic_path`, and stops when the command closes its
input, exits or terminates it (SIGTERM: the file it was writing is removed). Should it fail
to start or die, the command draws the remaining figures itself (logged).
"""

from __future__ import annotations

import logging
import os
import pickle
import signal
import subprocess
import sys
import traceback
from pathlib import Path

log = logging.getLogger(__name__)

STOP_TIMEOUT_S = 5.0  # how long a closed or terminated helper may take to exit


class FigureDrawingError(RuntimeError):
    """A figure failed in the helper process: its type and message, the helper's
    traceback in the notes."""


class FigureDrawer:
    """Draws figure jobs (`figure_jobs`, drawn by `figures.draw`) into files: in a helper process
    (`helper=True`, started at once so its imports overlap the caller's work; `submit`
    returns at once, `finish` waits) or in this process (`submit` draws before returning).
    A context manager: leaving the block normally waits for the figures and stops the
    helper; leaving it by an exception (a Ctrl-C) terminates the helper first, so no file
    is written after the caller has cleaned up."""

    def __init__(self, helper: bool = False) -> None:
        self._proc: subprocess.Popen | None = None
        self._sent: list[tuple[object, Path]] = []
        self.drawn: list[Path] = []
        if helper:
            try:
                self._proc = subprocess.Popen(
                    [sys.executable, "-m", __name__], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                    stderr=subprocess.DEVNULL, start_new_session=True)
            except OSError as exc:
                log.info("figure helper did not start (%s): drawing in this process", exc)

    @property
    def in_helper(self) -> bool:
        """Whether jobs go to a running helper process."""
        return self._proc is not None

    def submit(self, job, path: Path) -> None:
        """Draw `job` into `path`: hand it to the helper, or draw it now."""
        path = Path(path)
        if self._proc is not None:
            try:
                pickle.dump((job, str(path)), self._proc.stdin, protocol=pickle.HIGHEST_PROTOCOL)
                self._proc.stdin.flush()
                self._sent.append((job, path))
                return
            except OSError as exc:  # the helper is gone: this job and the rest are drawn here
                self._lost(f"it could not be sent a figure ({exc})")
        self.drawn.append(_draw_here(job, path))

    def finish(self) -> list[Path]:
        """Wait for every submitted figure; return the paths drawn, in submission order.
        Raises `FigureDrawingError` for a figure that failed in the helper."""
        while self._sent:
            job, path = self._sent[0]
            try:
                reply = pickle.load(self._proc.stdout)
            except (EOFError, OSError, pickle.UnpicklingError) as exc:
                self._lost(f"it stopped before answering ({type(exc).__name__})")
                for job, path in self._sent:
                    self.drawn.append(_draw_here(job, path))
                self._sent.clear()
                break
            self._sent.pop(0)
            if reply[0] == "error":
                _, kind, message, trace = reply
                error = FigureDrawingError(f"{kind} in the figure helper drawing {path.name}: {message}")
                error.add_note(trace)
                raise error
            self.drawn.append(Path(reply[1]))
        return list(self.drawn)

    def _lost(self, why: str) -> None:
        log.warning("figure helper lost: %s; drawing in this process", why)
        self.terminate()

    def close(self) -> None:
        """Close the helper's input and wait for it to exit (it ends after its last job)."""
        if self._proc is None:
            return
        proc, self._proc = self._proc, None
        try:
            proc.stdin.close()
        except OSError:
            pass
        try:
            proc.wait(STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        proc.stdout.close()

    def terminate(self) -> None:
        """Stop the helper now (SIGTERM: the file it was writing is removed) and wait."""
        if self._proc is None:
            return
        self._proc.terminate()
        self.close()

    def __enter__(self) -> FigureDrawer:
        return self

    def __exit__(self, kind, exc, tb) -> None:
        if kind is None:
            try:
                self.finish()
            finally:
                self.close()
        else:
            self.terminate()


def _draw_here(job, path: Path) -> Path:
    from factorgraph_planner.sim import figures

    return figures.draw(job, path)


def _stop(signum, frame) -> None:
    raise SystemExit(128 + signum)  # unwinds atomic_path: no partial file stays


def serve(requests, replies) -> None:
    """The helper's loop: import matplotlib and warm it up, then for every (job, path)
    unpickled from `requests` draw it and pickle ("ok", path) or ("error", type, message,
    traceback) to `replies`; return at the end of `requests`."""
    from factorgraph_planner.sim import figures

    figures.warm_up()
    while True:
        try:
            job, path = pickle.load(requests)
        except EOFError:
            return
        try:
            reply = ("ok", str(figures.draw(job, Path(path))))
        except Exception as exc:
            reply = ("error", type(exc).__name__, str(exc), traceback.format_exc())
        pickle.dump(reply, replies, protocol=pickle.HIGHEST_PROTOCOL)
        replies.flush()


def main() -> None:
    """Run as the helper: Ctrl-C ignored (the command decides), SIGTERM ends it cleanly;
    the protocol on the original stdout, which nothing else may write to."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _stop)
    replies = os.fdopen(os.dup(1), "wb")
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    sys.stdout = open(devnull, "w", closefd=False)
    serve(sys.stdin.buffer, replies)


if __name__ == "__main__":
    main()
