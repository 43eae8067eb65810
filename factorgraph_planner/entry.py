"""The `fgplan` executable: the command line (`cli.app`) behind a guard for Ctrl-C pressed
while its libraries still load, before the commands' own handling (`cli._bad_input_exits`:
exit 130, one line, the run's outputs removed) is in place."""

from __future__ import annotations

import sys

from factorgraph_planner.errors import caused_by_interrupt


def main() -> None:
    """Import the command line and run it; Ctrl-C during the import exits 130 with one line."""
    try:
        from factorgraph_planner.cli import app
    except BaseException as exc:
        if caused_by_interrupt(exc):
            print("interrupted while starting: nothing was written", file=sys.stderr)
            raise SystemExit(130) from None
        raise
    app()
