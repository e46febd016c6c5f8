"""``propose(campaign_dir, config)``: the batch of UCB picks, decoded and written as MCAP.

Reads the campaign (manifest, dataset) and the fitted model (``load_model``), picks ``n`` latent
points (``acquisition.batch``), decodes them to trajectories at the demos' rate and median
duration, clips them to the joint limits, writes ``proposals/iter_XXX/`` complete or not at all,
and commits it with ``manifest.iteration`` (one :meth:`Campaign.commit`).
"""

from __future__ import annotations

import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from ordirl_batch.acquisition.batch import BatchPick, select_batch
from ordirl_batch.acquisition.box import SearchBox
from ordirl_batch.acquisition.information import select_information_batch
from ordirl_batch.acquisition.kappa import FixedKappa, KappaRule, VariableKappa
from ordirl_batch.acquisition.mixtures import elite_mixtures
from ordirl_batch.acquisition.top_tier import p_top
from ordirl_batch.campaign import Campaign, tier_index, writes_campaign
from ordirl_batch.errors import CampaignError
from ordirl_batch.propose import limits as joint_limits
from ordirl_batch.propose.config import UCB_MODES, ProposeConfig, ProposeReport
from ordirl_batch.propose.decode import (
    decode_latent,
    decode_weights,
    executed_weights,
    timing_from_dataset,
)
from ordirl_batch.propose.export import (
    check_writable,
    controller_layout,
    make_executable,
    next_iteration,
    write_iteration,
)
from ordirl_batch.propose.record import Proposal, ProposalRecord, episode_id

LANDING_CANDIDATES = 256  # Sobol candidates of an explore rule scored where they land


def _kappa_rule(config: ProposeConfig, Z_labelled: np.ndarray, box: SearchBox) -> KappaRule:
    if config.fixed_kappa is not None:
        return FixedKappa(config.fixed_kappa)
    # Eq. (8): the density counts the labelled samples (the Data of Algorithm 1).
    return VariableKappa(Z_labelled, box, config.lambda_)


@writes_campaign("propose")
def propose(campaign_dir: str | Path, config: ProposeConfig | None = None) -> ProposeReport:
    """Write the next proposal batch of the campaign; see the module docstring. Holds the
    campaign lock throughout (keyword ``wait``)."""
    from ordirl_batch.model.stage import load_model  # torch only when proposing

    config = config or ProposeConfig()
    t0 = time.perf_counter()
    campaign = Campaign(campaign_dir)
    manifest = campaign.read_manifest()
    check_writable(campaign, manifest)
    df = campaign.read_dataset(manifest)
    model_dir = campaign.model_dir_of(manifest)  # the model this batch is proposed with
    fitted = load_model(campaign.root, model_dir)
    ids = df["episode_id"].to_list()
    if list(fitted.episode_ids) != ids:
        raise CampaignError(f"the model was fitted on {len(fitted.episode_ids)} episodes, the "
                            f"dataset has {len(ids)} (or other ones): run `ordirl fit` first",
                            model_dir)
    Z = np.asarray(fitted.Z, dtype=np.float64)
    y = np.asarray(fitted.y)
    changed = [e for e, a, b in zip(ids, y.tolist(), tier_index(df), strict=True) if a != b]
    if changed:
        raise CampaignError(f"labels changed since the model was fitted (episodes "
                            f"{changed[:5]}{' ...' if len(changed) > 5 else ''}): run `ordirl fit` "
                            f"first", model_dir)
    box = SearchBox.from_points(Z, config.margin)
    limits = joint_limits.resolve(manifest.channels, df, manifest.n_basis, config.urdf,
                                  config.execution.limits)
    controllers = controller_layout(manifest, config.execution.controller_topics)
    timing = timing_from_dataset(df)
    iteration = next_iteration(campaign, manifest)
    new_ids = [episode_id(iteration, i) for i in range(config.n)]
    clash = sorted(set(new_ids) & set(ids))
    if clash:
        raise CampaignError(f"episode ids {clash} are already in the dataset",
                            campaign.dataset_path)

    if config.mode == "explore" and config.explore != "eq8":
        land = None
        if config.landing:
            def land(C: np.ndarray) -> np.ndarray:
                return _landing(fitted, fitted.decode(C)[0], manifest, timing, limits)
        batch = select_information_batch(fitted.reward, box, config.n, rule=config.explore,
                                          seed=config.seed, options=config.ucb,
                                          samples=Z[y >= 0], landing=land,
                                          n_candidates=LANDING_CANDIDATES if land else None)
        region = None
    elif config.mode in UCB_MODES:
        batch = _select(fitted.reward, box, _kappa_rule(config, Z[y >= 0], box), config)
        region = None
    else:
        batch, region, W_picked = _select_top(fitted, df, box, config, timing, limits,
                                              manifest)
    # Every proposal's probability of the top tier, under the fitted model (no believed labels).
    top = p_top(fitted.reward, batch.Z)
    lambda_ = config.lambda_ if config.mode == "explore" and config.explore == "eq8" else None
    if region is None:
        decoded = decode_latent(batch.Z, fitted.decode, manifest.n_basis, manifest.n_dofs,
                                timing, limits)
    else:  # elite mixtures go out as their own weights, trust-region points decoded
        decoded = decode_weights(W_picked, manifest.n_basis, manifest.n_dofs, timing, limits)
    plans = make_executable(new_ids, decoded.W, manifest, df, timing, limits, config.execution)
    mode = config.mode
    folder = campaign.iteration_dir(iteration)
    proposals = []  # one Proposal each: its MCAP record, manifest entry and report line
    for p, eid, plan, pt in zip(batch.picks, new_ids, plans, top, strict=True):
        clipped = plan.motion.clipped
        channels = [c for c, flag in zip(manifest.channels, clipped, strict=True) if flag]
        record = ProposalRecord(
            episode_id=eid, iteration=iteration, index=p.index, z=tuple(p.z.tolist()), mu=p.mu,
            sigma=p.sigma, kappa=p.kappa, ucb=p.ucb, model_hash=fitted.model_hash, mode=mode,
            clipped=bool(clipped.any()), believed_tier=p.believed_tier,
            lambda_=lambda_, seed=config.seed,
            clipped_channels=tuple(channels), limits=limits.source,
            time_scale=plan.motion.time_scale, stop_s=plan.motion.stop_s or None,
            joint_limits=limits.to_json(manifest.channels),
            p_top=float(pt))
        proposals.append(Proposal(record, manifest.tiers[p.believed_tier], folder,
                                  plan.preflight))
    batch_manifest: dict[str, Any] = {
        "format_version": 1, "iteration": iteration,
        "created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
        "mode": mode, "kappa": config.fixed_kappa,
        "lambda": lambda_,
        "explore_rule": config.explore if mode == "explore" else None,
        "n": config.n, "seed": config.seed, "model_hash": fitted.model_hash,
        "latent_dim": int(Z.shape[1]),
        "search_box": box.to_dict() | {"margin": config.margin},
        **({} if region is None else {"trust_region": region.to_dict()}),
        "timing": {"rate_hz": timing.rate_hz, "duration_s": timing.duration_s,
                   "n_steps": timing.n_steps},
        "limits": limits.to_json(manifest.channels) | {
            "urdf": None if config.urdf is None else str(config.urdf),
            "demo_margin": config.execution.limits.demo_margin},
        "controllers": controllers,
        "topic": manifest.topic, "schema_name": manifest.schema_name,
        "channels": list(manifest.channels), "tiers": list(manifest.tiers),
        "proposals": [q.manifest_entry() for q in proposals],
    }
    # One commit: the complete folder (with a copy of the model loaded above), then the manifest
    # that counts it. A kill before the manifest's replace leaves an uncounted folder, which
    # readers ignore and the next writer removes.
    with campaign.commit(manifest) as commit:
        write_iteration(campaign, manifest, iteration, [e.motion for e in plans],
                        [q.record for q in proposals],
                        batch_manifest, model_dir=model_dir, controllers=controllers)
        commit.manifest = manifest.replace(iteration=iteration)
    return ProposeReport(iteration=iteration, directory=folder, mode=mode,
                         proposals=tuple(proposals), limits_source=limits.source,
                         elapsed_s=time.perf_counter() - t0,
                         labels_template=folder / "labels_template.csv")


def _select_top(fitted: Any, df: Any, box: SearchBox, config: ProposeConfig, timing: Any,
                limits: Any, manifest: Any):
    """Modes top / best: candidate plans are elite mixtures (weights) and decoded trust-region
    points; each is scored, and kept apart from the other picks, where its execution lands in
    the latent space: its trajectory clipped to the limits, fitted again and projected (the
    point its label will be given at). Scoring a trust-region point where it is, not where it
    lands, trusted the reward model's variance in a gap between clusters of demonstrations,
    whose points decode to motions that the limits clip onto the edge of a cluster; and two
    plans clipped onto the same motion were a duplicate that the separation, measured at the
    points themselves, let through. Returns the batch, the region and the plans' weights."""
    from ordirl_batch.acquisition.top_tier import lengthscales, pick_batch, region_candidates

    Z, y = np.asarray(fitted.Z, dtype=np.float64), np.asarray(fitted.y)
    lab = y >= 0
    W = np.asarray(df["weights"].to_numpy(), dtype=np.float64).reshape(df.height, -1)
    mu, _ = fitted.reward.predict(Z[lab])
    rng = np.random.default_rng([config.seed, 10])
    W_mix = elite_mixtures(W[lab], y[lab], mu, config.top.n_mixtures, rng, config.top.k_min)
    if config.top.best_mixtures and np.sum(y[lab] == y[lab].max()) < config.top.k_min:
        W_mix = np.vstack([W_mix, elite_mixtures(W[lab], y[lab], mu, config.top.best_mixtures,
                                                 rng, 1)])
    Z_region, region = region_candidates(fitted.reward, box, Z[lab], y[lab], seed=config.seed,
                                         options=config.top)
    W_plan = np.vstack([W_mix, fitted.decode(Z_region)[0]])
    if W_plan.shape[0] == 0:
        raise CampaignError("top-tier batch: no candidates (n_candidates = 0 and no mixtures)")
    if config.top.landing:
        Z_land = _landing(fitted, W_plan, manifest, timing, limits)
    else:  # session 1's rule (kept for the benchmark): mixtures projected, region points as is
        Z_mix = fitted.gplvm.project(W_mix) if fitted.gplvm is not None else W_mix
        Z_land = np.vstack([Z_mix, Z_region])
    novel = config.top.novel and config.mode == "top"
    batch, index = pick_batch(fitted.reward, Z_land, config.n,
                              lengthscales(fitted.reward, box.dim, box), config.top,
                              avoid=Z[lab] if novel else None)
    return batch, region, W_plan[index]


def _landing(fitted: Any, W_plan: np.ndarray, manifest: Any, timing: Any,
             limits: Any) -> np.ndarray:
    """Where the executions of the plans ``W_plan (m, D)`` will be labelled ``(m, q)``: each
    trajectory clipped to the limits, fitted again and projected into the fixed latent space."""
    from ordirl_batch.model.latent import PROJECT_MAX_ITER

    W_exec = executed_weights(W_plan, manifest.n_basis, manifest.n_dofs, timing, limits)
    return (fitted.gplvm.project(W_exec, PROJECT_MAX_ITER) if fitted.gplvm is not None
            else W_exec)


def _select(model: Any, box: SearchBox, rule: KappaRule, config: ProposeConfig):
    if not config.progress:
        return select_batch(model, box, rule, config.n, seed=config.seed, options=config.ucb)
    from rich.console import Console
    from rich.progress import Progress

    with Progress(console=Console(stderr=True), transient=True) as bar:
        task = bar.add_task("choosing proposals", total=config.n)

        def on_pick(_: BatchPick) -> None:
            bar.advance(task)

        return select_batch(model, box, rule, config.n, seed=config.seed, options=config.ucb,
                            on_pick=on_pick)
