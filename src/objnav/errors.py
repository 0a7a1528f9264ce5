"""Errors a user can fix, told in one line: the base every stage's input error derives from.

A :class:`UserError` is a mistake in what the user gave (a file, a setting, an output
folder) or in the machine it ran on (permissions, a full disk, a killed worker). The
command line prints it as one line naming the file and field and exits with status 2
(:mod:`objnav.cli`); anything else is a bug and keeps its traceback. Each stage keeps its
own subclass (``EvalError``, ``CheckpointError``, ...) so library callers can catch
narrowly; worker processes send a user error back as the exception itself (it pickles
with its fields), so it reaches the user as the same line (:mod:`objnav.procs`).
"""

from __future__ import annotations

import errno
import os
from pathlib import Path

USER_ERROR_EXIT = 2  # the CLI's exit status for bad input (click uses 2 for usage errors too)


class UserError(Exception):
    """Bad input or environment; ``file`` and ``field`` say where when known."""

    def __init__(self, message: str, *, file: Path | str | None = None, field: str | None = None) -> None:
        super().__init__(message)
        self.file = None if file is None else str(file)
        self.field = field

    def line(self) -> str:
        """The message as one line (a nested message's line breaks become spaces)."""
        return " ".join(part.strip() for part in str(self).splitlines() if part.strip())


class OutputError(UserError):
    """An output that cannot be written: permissions, a full disk, a folder another run holds."""


class WorkerLostError(UserError):
    """A worker process died without reporting (killed, out of memory)."""


def os_reason(err: OSError) -> str:
    """The operating system's reason in words ("No space left on device")."""
    if err.strerror:
        return err.strerror
    return str(err) or (errno.errorcode.get(err.errno, "") if err.errno else "") or type(err).__name__


def output_error(path: Path | str, err: OSError, hint: str = "nothing already written was changed",
                 action: str = "write") -> OutputError:
    """An :class:`OutputError` for ``err`` raised while writing ``path`` ("cannot <action>")."""
    return OutputError(f"{path}: cannot {action} ({os_reason(err)}); {hint}", file=path)


def os_error_line(err: OSError) -> str:
    """One line for an ``OSError`` that no stage turned into a user error."""
    reason = os_reason(err)
    return f"{os.fsdecode(err.filename)}: {reason}" if err.filename is not None else reason
