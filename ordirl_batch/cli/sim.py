"""``ordirl sim demos`` and ``ordirl sim execute``: the simulated arm and teacher (pybullet)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.progress import Progress

from ordirl_batch.cli.common import err, handles_errors, out

app = typer.Typer(help="The simulated robot (pybullet KUKA iiwa) folding a towel, and its teacher.",
                  no_args_is_help=True)

NTiers = Annotated[int, typer.Option("--n-tiers", help="Number of tiers the teacher gives.")]
Mode = Annotated[str, typer.Option("--teacher", help="regions (Sec. IV-C bands) or eq10.")]
NoiseVar = Annotated[float, typer.Option("--noise-var",
                                         help="Variance of the noise added to the true reward "
                                              "before it becomes a tier (Sec. IV-D).")]
Seed = Annotated[int, typer.Option("--seed", help="Random seed.")]


def _teacher(n_tiers: int, mode: str, noise_var: float, seed: int):
    from ordirl_batch.sim.fold_task import FoldTask
    from ordirl_batch.sim.teacher import Teacher

    return FoldTask(n_tiers=n_tiers), Teacher(n_tiers=n_tiers, mode=mode, noise_var=noise_var,
                                              seed=seed)


def _summary(rollouts: list, labels: Path) -> None:
    tiers = [r.tier for r in rollouts]
    counts = ", ".join(f"tier {k}: {tiers.count(k)}" for k in sorted(set(tiers)))
    out.print(f"{len(rollouts)} episodes ({counts}); labels in {labels}, hidden true reward in "
              f"{labels.parent / 'truth.csv'}")


@app.command("demos")
@handles_errors
def demos(
    out_dir: Annotated[Path, typer.Option("--out", help="Folder for the MCAP files and labels.")],
    n: Annotated[int, typer.Option("--n", help="Number of demonstrations.")] = 20,
    seed: Seed = 0,
    n_bad: Annotated[int | None, typer.Option("--n-bad", help="Clearly bad demonstrations "
                                                  "(default: min(3, n // 5)).")] = None,
    n_tiers: NTiers = 3,
    mode: Mode = "regions",
    noise_var: NoiseVar = 0.0,
) -> None:
    """Record kinesthetic-like fold demonstrations (human variability), labelled by the teacher."""
    from ordirl_batch.sim.demos import DemoConfig, make_demos
    from ordirl_batch.sim.rollout import LABELS_FILE

    task, teacher = _teacher(n_tiers, mode, noise_var, seed)
    cfg = DemoConfig(n=n, seed=seed, n_bad=n_bad, task=task, teacher=teacher)
    with Progress(console=err, transient=True, disable=not err.is_terminal) as bar:
        job = bar.add_task("recording demonstrations", total=n)
        rollouts = make_demos(cfg, out_dir, on_episode=lambda _: bar.advance(job))
    _summary(rollouts, out_dir / LABELS_FILE)


@app.command("execute")
@handles_errors
def execute(
    proposals_dir: Annotated[Path, typer.Argument(help="Folder of proposal MCAP files.")],
    out_dir: Annotated[Path, typer.Option("--out", help="Folder for the executed recordings.")],
    seed: Seed = 0,
    n_tiers: NTiers = 3,
    mode: Mode = "regions",
    noise_var: NoiseVar = 0.0,
) -> None:
    """Run each proposal on the simulated arm, record it, and write the teacher's labels.csv."""
    from ordirl_batch.sim.execute import execute_proposals

    task, teacher = _teacher(n_tiers, mode, noise_var, seed)
    rollouts: list = []
    with Progress(console=err, transient=True, disable=not err.is_terminal) as bar:
        job = bar.add_task("executing proposals", total=len(list(proposals_dir.glob("*.mcap"))))

        def _done(ro) -> None:
            rollouts.append(ro)
            bar.advance(job)

        labels = execute_proposals(proposals_dir, out_dir, task=task, teacher=teacher,
                                   on_episode=_done)
    _summary(rollouts, labels)
