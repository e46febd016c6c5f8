"""The ``ordirl`` command line: one module per command, joined here.

Each command parses its options, builds a config, calls the library and prints a short report.
"""

from __future__ import annotations

import typer

app = typer.Typer(
    name="ordirl",
    help="Learn a reward from tier-graded robot demonstrations (OrdIRL) and propose what to try next.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

# Commands are registered below, one module each (cli/<command>.py).


def main() -> None:  # pragma: no cover - console-script entry point
    app()


if __name__ == "__main__":  # pragma: no cover
    main()
