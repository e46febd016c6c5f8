"""What every command shares: turning project errors into one line and an exit code."""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable
from typing import Any, TypeVar

import typer
from rich.console import Console

from ordirl_batch.errors import OrdirlError

F = TypeVar("F", bound=Callable[..., Any])

# Reports go to stdout; errors, warnings and progress bars to stderr.
out = Console(highlight=False)
err = Console(stderr=True, highlight=False)


def handles_errors(fn: F) -> F:
    """Run a command; an :class:`OrdirlError` becomes ``error: <message>`` on stderr, exit 2."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except OrdirlError as e:
            # Plain write, not rich: the message must stay one line whatever the terminal width.
            sys.stderr.write(f"error: {e}\n")
            raise typer.Exit(code=e.exit_code) from None
        except KeyboardInterrupt:
            sys.stderr.write("interrupted: nothing was written\n")
            raise typer.Exit(code=130) from None

    return wrapper  # type: ignore[return-value]


def warn(message: str) -> None:
    """A warning line on stderr (for instance, a truncated file that was recovered)."""
    sys.stderr.write(f"warning: {message}\n")
