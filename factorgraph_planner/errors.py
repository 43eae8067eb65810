"""Errors raised at the user: each names the file, the field and the reason."""

from __future__ import annotations


class PlannerInputError(ValueError):
    """Bad input (a scene, a trajectory, a demonstration file): names where and why.

    The CLI turns it into exit status 2 and a one-line message, never a traceback.
    """

    def __init__(self, reason: str, *, file: str | None = None, field: str | None = None):
        self.reason = reason
        self.file = file
        self.field = field
        where = ": ".join(part for part in (file, field) if part)
        super().__init__(f"{where}: {reason}" if where else reason)

    def in_file(self, file: str | None) -> PlannerInputError:
        """The same error, naming `file` when it did not name one yet."""
        return self.located(file=file)

    def located(self, file: str | None = None, field: str | None = None) -> PlannerInputError:
        """The same error, naming `file` and `field` where it did not name them yet."""
        if (self.file or not file) and (self.field or not field):
            return self
        return PlannerInputError(self.reason, file=self.file or file, field=self.field or field)


def caused_by_interrupt(exc: BaseException) -> bool:
    """Whether `exc` is Ctrl-C or was raised while handling it (an extension module's
    "initialization failed" ImportError when the interrupt lands in its import)."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


class InterruptNotice:
    """Whether this process already told the user it was interrupted (the commands' handler
    does, with what it removed; the executable's guard says so only when nothing did)."""

    reported = False


INTERRUPT_NOTICE = InterruptNotice()
