"""Smoke run of the reward-model suite (benchmarks/fit.py --quick) and its pieces."""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks import fit as suite
from benchmarks.fit_families import FAMILIES, make_instance


def test_quick_suite_reports_both_sets_and_the_targets():
    res = suite.main(["--quick", "--families", "projectile,raters",
                      "--methods", "ordirl,paper,trex"])
    assert res["tuning_seeds"] == [0] and res["reporting_seeds"] == [1000]
    rep = res["reporting"]
    assert {r["seed"] for r in rep["rows"]} == {1000}  # the reporting set holds only its seeds
    by = rep["summary"]["raters"]
    assert set(by) == {"ordirl", "paper", "trex"}
    assert "ece" in by["ordirl"] and "ece" not in by["trex"]  # T-REX has no tier probabilities
    row = next(r for r in rep["rows"] if r["family"] == "raters")
    eff, true = row["methods"]["ordirl"]["rater_effects"], row["true_raters"]
    err = [abs(eff[k]["offset"] - true[k]["offset"]) for k in true]
    assert rep["targets"]["raters"]["offset_within_0.2"] == pytest.approx(
        np.mean(np.array(err) <= 0.2))
    assert rep["targets"]["raters"]["offset_abs_err_mean"] == pytest.approx(np.mean(err))


def test_every_family_draws_a_valid_instance_and_the_sets_are_disjoint():
    for fam in FAMILIES:
        a, b = make_instance(fam, 0), make_instance(fam, 1000)
        assert np.unique(a.y).size >= 2 and a.y.max() < a.n_classes
        assert a.Xt.shape[0] == a.truth.shape[0] == a.yt.shape[0]
        assert not np.array_equal(a.X[:3], b.X[:3])
    r = make_instance("raters", 3)
    assert abs(sum(v["offset"] for v in r.true_raters.values())) < 1e-12  # centred
    assert sorted(set(r.raters)) == sorted(r.true_raters)


def test_ece_is_zero_for_calibrated_and_large_for_overconfident_predictions():
    rng = np.random.default_rng(0)
    p = np.tile([0.7, 0.2, 0.1], (20000, 1))
    y = rng.choice(3, size=20000, p=[0.7, 0.2, 0.1])
    assert suite.ece(p, y) < 0.01
    assert suite.ece(np.tile([0.99, 0.005, 0.005], (20000, 1)), y) > 0.25
