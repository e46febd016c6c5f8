"""Smoke runs of the paper benchmarks on a tiny budget (``--quick``, one seed)."""

import json

import numpy as np
import pytest

from benchmarks import paper_iv_a, paper_iv_d


def test_iv_d_quick_writes_table_json_and_figures(tmp_path, capsys):
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(3)
    try:
        res = paper_iv_d.main(["--quick", "--seeds", "1", "--out", str(tmp_path)])
        assert torch.get_num_threads() == 3  # main ran on one thread and restored the setting
    finally:
        torch.set_num_threads(before)
    saved = json.loads((tmp_path / "paper_iv_d_quick.json").read_text())
    assert saved["noise_var"] == [0.0, 0.25]
    assert {p for p in saved["plots"]} == {"paper_iv_d_quick_fig6.png", "paper_iv_d_quick_fig7.png"}
    assert all((tmp_path / p).stat().st_size > 0 for p in saved["plots"])
    for m in paper_iv_d.METHODS:
        raw, aff = np.array(res["summary"][m]["raw"]), np.array(res["summary"][m]["affine"])
        assert np.all(np.isfinite(raw)) and np.all(aff[:, 0] > 0)
        # the best affine map includes the identity, so it never does worse than the raw fit
        assert np.all(aff[:, 0] <= raw[:, 0] + 1e-12)
    assert "paper OrdIRL" in capsys.readouterr().out


def test_iv_a_quick_runs_algorithm_1_for_both_policies(tmp_path):
    res = paper_iv_a.main(["--quick", "--seeds", "1", "--out", str(tmp_path)])
    assert (tmp_path / "paper_iv_a_quick.json").exists()
    assert (tmp_path / "paper_iv_a_quick_fig2.png").exists()
    for policy in paper_iv_a.POLICIES:
        (added,) = res["added"][policy]
        assert len(added) == res["n_added"] == 2
        z = np.array([a["z"] for a in added])
        assert np.all((z >= 0) & (z <= np.pi / 2))
        kappa = np.array([a["kappa"] for a in added])
        if policy == "exploit":
            np.testing.assert_array_equal(kappa, 2.0)
        else:
            assert np.all((kappa > 0) & (kappa <= 10.0))
        assert res["summary"][policy]["both"] <= res["summary"][policy]["near_low"]


def test_bad_arguments_exit_cleanly():
    with pytest.raises(SystemExit):
        paper_iv_d.main(["--seeds", "0"])


def test_iv_b_quick_runs_the_latent_loop_for_both_policies(tmp_path):
    from benchmarks import paper_iv_b

    res = paper_iv_b.main(["--quick", "--seeds", "1", "--out", str(tmp_path)])
    assert (tmp_path / "paper_iv_b_quick.json").exists()
    assert {p for p in res["plots"]} == {"paper_iv_b_quick_fig3.png", "paper_iv_b_quick_fig4.png"}
    (C,) = res["tiers"]
    for policy in paper_iv_b.POLICIES:
        (run,) = res["runs"][C][policy]
        assert len(run["added_rewards"]) == len(run["added_tiers"]) == res["n_added"]
        assert np.all(np.array(run["added_rewards"]) <= 0)  # minus squared distances
        assert len(run["mse"]) == res["n_added"] + 1
        assert np.all(np.isfinite(run["mse"])) and min(run["mse"]) > 0


def test_iv_c_quick_reuses_the_robot_campaign(tmp_path):
    from benchmarks import paper_iv_c

    res = paper_iv_c.main(["--quick", "--seeds", "1", "--out", str(tmp_path)])
    assert (tmp_path / "robot_campaign.json").exists()
    assert (tmp_path / "paper_iv_c_quick.json").exists()
    assert [r["iteration"] for r in res["table_ii"]] == [0, 1]
    assert res["table_ii"][0]["paper_mean_tier"] == 0.85
    assert 0.0 <= res["table_ii"][0]["mean_tier"] <= 2.0


def test_iv_c_reuse_reads_a_campaign_json_without_rerunning(tmp_path):
    from benchmarks import paper_iv_c

    rows = [{"iteration": i, "mean_tier": t, "ci95_tier": 0.1, "share_full_batch": f}
            for i, t, f in [(0, 0.8, None), (1, 1.4, 0.2), (2, 1.9, 0.6)]]
    src = tmp_path / "robot_campaign.json"
    src.write_text(json.dumps({"seeds": 3, "quick": False, "per_iteration": rows,
                               "median_first_full": 2.0, "aim_met": True}))
    res = paper_iv_c.main(["--reuse", str(src), "--out", str(tmp_path)])
    saved = json.loads((tmp_path / "paper_iv_c.json").read_text())
    assert saved["table_ii"] == res["table_ii"]
    assert [r["paper_mean_tier"] for r in res["table_ii"]] == [0.85, 1.20, 1.40]
    assert res["seeds"] == 3 and res["median_first_full"] == 2.0
