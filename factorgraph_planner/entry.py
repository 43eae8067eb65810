"""The `fgplan` executable: the command line (`cli.app`) behind a guard for Ctrl-C pressed
outside the commands' own handling (`cli._bad_input_exits`: exit 130, one line, the run's
outputs removed): while the libraries load, while typer builds the commands or parses the
line. There too it exits 130 with one line."""

from __future__ import annotations

import _thread
import gc
import sys
import threading

from factorgraph_planner.errors import INTERRUPT_NOTICE, caused_by_interrupt

REINTERRUPT_S = 0.02  # s after a swallowed Ctrl-C that it is raised again


class _Reinterrupt(threading.Timer):
    """The timer that raises a swallowed Ctrl-C again in the main thread."""

    def __init__(self) -> None:
        super().__init__(REINTERRUPT_S, _thread.interrupt_main)
        self.daemon = True


def _interrupt_again(unraisable) -> None:
    """`sys.unraisablehook`: a Ctrl-C that lands in a C library's callback into Python
    (llvmlite's, while numba compiles the kernels on a cold cache) cannot propagate from it,
    and Python would print "Exception ignored" with a traceback and carry on; it is raised
    again in the main thread `REINTERRUPT_S` later, after the callback has returned (should
    it land in one again, this hook schedules it once more), so that it ends the run as any
    Ctrl-C does. Anything else goes to Python's own hook."""
    if isinstance(unraisable.exc_value, KeyboardInterrupt):
        if not any(isinstance(t, _Reinterrupt) for t in threading.enumerate()):  # one Ctrl-C, one
            _Reinterrupt().start()
        return
    sys.__unraisablehook__(unraisable)


def main() -> None:
    """Import the command line and run it. Ctrl-C outside a command's own handling (while
    the libraries load, while typer builds the commands or parses the line) exits 130 with
    one line, as it does inside one; so does one that lands in a C library's callback
    (`_interrupt_again`)."""
    sys.unraisablehook = _interrupt_again
    try:
        from factorgraph_planner import cli
        from factorgraph_planner.cli import app

        cli.FIGURES_IN_HELPER = True  # a fresh process: its figures load matplotlib beside the plan
    except BaseException as exc:
        if caused_by_interrupt(exc):
            print("interrupted while starting: nothing was written", file=sys.stderr)
            raise SystemExit(130) from None
        raise
    try:
        app()
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        raise SystemExit(130) from None
    except SystemExit as exc:
        if exc.code == 130 and not INTERRUPT_NOTICE.reported:  # typer's own silent exit on Ctrl-C
            print("interrupted", file=sys.stderr)
        raise
    finally:
        # The interpreter's shutdown collects the whole heap, numba's many type objects
        # included: 0.3-0.4 s after a plan. Frozen objects are left to the process's exit.
        gc.freeze()
