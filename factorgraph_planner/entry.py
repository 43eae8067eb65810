"""The `fgplan` executable: the command line (`cli.app`) behind a guard for Ctrl-C pressed
outside the commands' own handling (`cli._bad_input_exits`: exit 130, one line, the run's
outputs removed): while the libraries load, while typer builds the commands or parses the
line. There too it exits 130 with one line."""

from __future__ import annotations

import sys

from factorgraph_planner.errors import INTERRUPT_NOTICE, caused_by_interrupt


def main() -> None:
    """Import the command line and run it. Ctrl-C outside a command's own handling (while
    the libraries load, while typer builds the commands or parses the line) exits 130 with
    one line, as it does inside one."""
    try:
        from factorgraph_planner.cli import app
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
