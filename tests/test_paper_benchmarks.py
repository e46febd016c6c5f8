"""Smoke runs of the paper benchmarks on a tiny budget (``--quick``, one seed)."""

import json

import numpy as np
import pytest

from benchmarks import paper_iv_a, paper_iv_d


def test_iv_d_quick_writes_table_json_and_figures(tmp_path, capsys):
    res = paper_iv_d.main(["--quick", "--seeds", "1", "--out", str(tmp_path)])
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
