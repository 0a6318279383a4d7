"""The user-facing error family and the one way console scripts report it.

Bad input is an exception whose ``str()`` is the whole one-line message (it names the
file, the line or key, and what is wrong); a console script prints it after its own
name and exits 2. Anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence

EXIT_OK = 0
EXIT_REFUSED = 1  # the vehicle refused, or a check found the mission unfit to fly
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130  # Ctrl-C, as shells report SIGINT


class UserError(Exception):
    """An error the user can fix; ``str()`` is a complete one-line message.

    The message is folded onto one line here, once, so that no caller can spill a
    multi-line dump (a quoted newline from an input file, say) into the terminal.
    """

    def __str__(self) -> str:
        return one_line(super().__str__())


class ConfigError(UserError, ValueError):
    """A configuration file is unreadable, incomplete or out of range."""


class InputError(UserError, ValueError):
    """An input file (cloud, path CSV, log) is unreadable or malformed."""


def one_line(message: str) -> str:
    """Fold a message onto one line so it can never spill a multi-line dump."""
    return " ".join(message.split())


def run_cli(prog: str, main: Callable[[Sequence[str] | None], int],
            argv: Sequence[str] | None = None) -> int:
    """Run ``main(argv)``; a ``UserError`` becomes ``prog: error: ...`` and exit 2."""
    try:
        return main(argv)
    except UserError as error:
        print(f"{prog}: error: {one_line(str(error))}", file=sys.stderr)
        return EXIT_BAD_INPUT
