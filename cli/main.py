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
from cli import ingest as _ingest  # noqa: E402
app.command("ingest")(_ingest.ingest_command)
from cli import sim as _sim  # noqa: E402
app.add_typer(_sim.app, name="sim")
from cli import demo as _demo  # noqa: E402
app.command("demo")(_demo.demo)
from cli import propose as _propose  # noqa: E402
app.command("propose")(_propose.propose_command)
from cli import status as _status  # noqa: E402
app.command("status")(_status.status_command)
from cli import view as _view  # noqa: E402
app.command("view")(_view.view_command)
from cli import fit as _fit  # noqa: E402
app.command("fit")(_fit.fit_command)


def main() -> None:  # pragma: no cover - console-script entry point
    app()


if __name__ == "__main__":  # pragma: no cover
    main()
