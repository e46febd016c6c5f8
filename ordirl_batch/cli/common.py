"""What every command shares: turning project errors into one line and an exit code."""

from __future__ import annotations

import functools
import sys
import warnings
from collections.abc import Callable
from typing import Annotated, Any, TypeVar

import typer
from rich.console import Console

from ordirl_batch.errors import OrdirlError
from ordirl_batch.lock import DEFAULT_WAIT_S

F = TypeVar("F", bound=Callable[..., Any])

# --wait of every command that writes the campaign (they hold its lock for their whole run).
Wait = Annotated[float, typer.Option(
    "--wait", min=0, help="Seconds to wait for another command writing the same campaign "
    "(0: fail at once, naming it).")]
WAIT_DEFAULT = DEFAULT_WAIT_S

# Reports go to stdout; errors, warnings and progress bars to stderr.
out = Console(highlight=False)
err = Console(stderr=True, highlight=False)


def handles_errors(fn: F) -> F:
    """Run a command; an :class:`OrdirlError` becomes ``error: <message>`` on stderr, exit 2.

    Warnings raised by libraries during the command are captured, not printed as they come:
    after a successful command each distinct one is a ``warning:`` line; after an error the
    error is the only line.
    """

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        with warnings.catch_warnings(record=True) as caught:
            try:
                result = fn(*args, **kwargs)
            except OrdirlError as e:
                # Plain write, not rich: the message must stay one line at any terminal width.
                sys.stderr.write(f"error: {e}\n")
                raise typer.Exit(code=e.exit_code) from None
            except KeyboardInterrupt:
                sys.stderr.write("interrupted: nothing was written\n")
                raise typer.Exit(code=130) from None
        for line in library_warnings(caught):
            warn(line)
        return result

    return wrapper  # type: ignore[return-value]


def library_warnings(caught: list[warnings.WarningMessage]) -> list[str]:
    """One line per distinct captured warning: ``<Category>: <first line of the message>``
    (deprecation notices are for developers, not users: left out)."""
    lines = []
    for w in caught:
        if issubclass(w.category, DeprecationWarning | PendingDeprecationWarning | ImportWarning):
            continue
        text = str(w.message).strip().splitlines()
        line = f"{w.category.__name__}: {text[0] if text else ''}"
        if line not in lines:
            lines.append(line)
    return lines


def warn(message: str) -> None:
    """A warning line on stderr (for instance, a truncated file that was recovered)."""
    sys.stderr.write(f"warning: {message}\n")
