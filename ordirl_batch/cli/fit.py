"""``ordirl fit``: the GPLVM latent space and the ordinal GP reward of a campaign."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ordirl_batch.cli.common import handles_errors, out
from ordirl_batch.constants import DEFAULT_LATENT_DIM

CampaignDir = Annotated[Path, typer.Option("--campaign", help="Campaign directory.")]
LatentDim = Annotated[int, typer.Option(
    "--latent-dim", min=0, help="GPLVM latent dimension; 0 models the reward on the weights.")]
Seed = Annotated[int, typer.Option("--seed", help="Seed of the restarts and the k folds.")]
Restarts = Annotated[int, typer.Option("--restarts", min=1,
                                       help="Starts of the hyperparameter fit.")]
Folds = Annotated[int, typer.Option("--folds", min=0, help="k of the k-fold check (0: skip).")]
RefitLatent = Annotated[bool, typer.Option(
    "--refit-latent", help="Retrain the GPLVM on all episodes (default: keep the campaign's "
                           "latent space and project new episodes into it).")]


def _fmt(values: list[float]) -> str:
    return "[" + ", ".join(f"{v:.3g}" for v in values) + "]"


@handles_errors
def fit_command(campaign: CampaignDir = Path("campaign"),
                latent_dim: LatentDim = DEFAULT_LATENT_DIM, seed: Seed = 0,
                restarts: Restarts = 2, folds: Folds = 5,
                refit_latent: RefitLatent = False) -> None:
    """Fit the latent space and the reward model; save CAMPAIGN/model/ and print a report."""
    from ordirl_batch.model.stage import FitConfig, fit_campaign

    r = fit_campaign(campaign, FitConfig(latent_dim=latent_dim, seed=seed, n_restarts=restarts,
                                         k_folds=folds, refit_latent=refit_latent))
    counts = ", ".join(f"{name}: {n}" for name, n in r.counts.items())
    out.print(f"fitted {r.n_labelled} labelled of {r.n_episodes} episodes ({counts})")
    if r.reconstruction is not None:
        out.print(f"latent space: GPLVM q={r.latent_dim}, weight reconstruction RMSE "
                  f"{r.reconstruction['gplvm_rmse']:.4g} (PCA q={r.latent_dim}: "
                  f"{r.reconstruction['pca_rmse']:.4g})")
        if r.latent is not None and r.latent["mode"] == "fixed":
            out.print(f"latent space kept from the first fit ({r.latent['n_train']} episodes); "
                      f"{r.latent['n_projected']} new episode(s) projected into it "
                      f"(--refit-latent retrains it)")
    else:
        out.print("latent space: none (reward on the weights directly)")
    out.print(f"training accuracy {r.train_accuracy:.3f}")
    k = r.kfold
    if k["accuracy"] is not None:
        out.print(f"{k['k']}-fold predictive accuracy {k['accuracy']:.3f}, log-likelihood "
                  f"{k['log_likelihood']:.3f} per episode ({k['n_evaluated']} scored, "
                  f"hyperparameters held at the full fit)")
    else:
        out.print("k-fold check: skipped")
    h = r.hyperparameters["reward"]
    out.print(f"reward: lengthscales {_fmt(h['lengthscale'])}, output scale "
              f"{h['outputscale']:.3g}, sigma {h['sigma']:.3g}, ELBO {r.elbo:.3f}")
    out.print(f"saved {r.model_dir} (model {r.model_hash[:12]}, {r.timings['total_s']:.1f} s)")
