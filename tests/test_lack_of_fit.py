"""The lack-of-fit test, calibrate's verdict, and Monte-Carlo families and replication."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from sim.dataset import encoder_angles, measured_poses, write_dataset
from sim.simulate import simulate
from sim.tracker import TrackerModel, rigid_fit
from sim.truth import TOOL_DEFINITION
from study.calibration import calibrate
from study.calibration.lack_of_fit import ALPHA, lack_of_fit, pose_noise
from study.cli import main
from study.experiments.statistics import paired_vs_random, replication_table


def _test(data):
    q, T = encoder_angles(data.poses), measured_poses(data.poses)
    result = calibrate(q, T)
    return lack_of_fit(result.residuals, result.scipy_result.jac, result.sigma, T,
                       data.poses["error_mm"].to_numpy())


def test_pose_noise_matches_simulated_rigid_fits():
    # the linearised covariance and fit residual against Monte-Carlo fits of noisy markers
    rng = np.random.default_rng(0)
    pose = np.eye(4)
    pose[:3, 3] = [100.0, -50.0, -1500.0]
    tracker = TrackerModel()
    cov, fit_square = pose_noise(pose[None], tracker)
    markers = TOOL_DEFINITION + pose[:3, 3]
    scale = np.linalg.norm(markers, axis=1)[:, None] / tracker.reference_mm
    sigma = np.array([tracker.sigma_lateral_mm] * 2 + [tracker.sigma_depth_mm]) * scale
    noisy = markers + rng.standard_normal((20000, 3, 3)) * sigma
    fitted, rms = rigid_fit(TOOL_DEFINITION, noisy)
    from sim.transforms import pose_error

    errors = pose_error(fitted, np.repeat(pose[None], len(fitted), axis=0))
    assert np.allclose(np.cov(errors.T), cov[0], rtol=0.05, atol=1e-3 * np.abs(cov).max())
    assert np.isclose(np.mean(3 * rms**2), fit_square[0], rtol=0.03)


def test_clean_robots_are_adequate_and_paper_robots_are_not():
    clean = [_test(simulate("clean", 20, 0, seed=s)) for s in range(300, 310)]
    assert sum(t.adequate for t in clean) >= 9
    assert 0.6 < np.median([t.statistic for t in clean]) < 1.6
    assert all(0.7 < t.noise_scale < 1.3 for t in clean)       # the tracker's own noise
    paper = [_test(simulate("paper", 20, 0, seed=s)) for s in range(300, 303)]
    assert not any(t.adequate for t in paper)
    assert all(t.p_value < ALPHA and t.statistic > 5 for t in paper)


def test_lack_of_fit_refuses_missing_noise_reports():
    data = simulate("clean", 20, 0, seed=1)
    q, T = encoder_angles(data.poses), measured_poses(data.poses)
    r = calibrate(q, T)
    with pytest.raises(ValueError, match="every fit error is 0"):
        lack_of_fit(r.residuals, r.scipy_result.jac, r.sigma, T, np.zeros(20))
    with pytest.raises(ValueError, match="one finite fit error"):
        lack_of_fit(r.residuals, r.scipy_result.jac, r.sigma, T, np.full(20, np.nan))


@pytest.mark.parametrize(("scenario", "verdict"), [("clean", "none found"),
                                                   ("paper", "LACK OF FIT")])
def test_calibrate_prints_the_verdict(tmp_path, capsys, scenario, verdict):
    write_dataset(simulate(scenario, 20, 10, seed=5), tmp_path / "ds")
    assert main(["calibrate", str(tmp_path / "ds")]) == 0
    assert verdict in capsys.readouterr().out
    assert main(["calibrate", str(tmp_path / "ds"), "--json", "--objective",
                 "unweighted"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert set(report["lack_of_fit"]) >= {"statistic", "p_value", "adequate"}
    assert report["lack_of_fit"]["adequate"] is (scenario == "clean")
    assert report["recovery_reference"] == "projected"


def _table(differences: dict[tuple[str, str], np.ndarray]) -> pd.DataFrame:
    rows = []
    n = len(next(iter(differences.values())))
    base = np.linspace(1.0, 2.0, n)
    for t in range(n):
        rows.append({"trial": t, "method": "random selection", "criterion": "-",
                     "true_translation_mm": base[t]})
        for (method, criterion), d in differences.items():
            rows.append({"trial": t, "method": method, "criterion": criterion,
                         "true_translation_mm": base[t] + d[t]})
    return pd.DataFrame(rows)


def test_identical_rows_are_one_family_member_and_detectable_effects_shrink():
    rng = np.random.default_rng(0)
    better = -0.2 + 0.1 * rng.standard_normal(60)
    table = _table({("elimination", "O1"): better, ("exhaustive", "O1"): better,
                    ("elimination", "O2"): 0.1 * rng.standard_normal(60)})
    out = paired_vs_random(table)
    assert out["family_size"].tolist() == [2, 2, 2]
    assert out["family_member"].tolist() == [0, 0, 1]
    assert out["p_holm"].iloc[0] == out["p_holm"].iloc[1]
    assert out["verdict"].iloc[0] == "better than random"
    big = paired_vs_random(_table({("elimination", "O1"): np.tile(better, 4)}))
    assert big["detectable_difference"].iloc[0] < out["detectable_difference"].iloc[0] / 1.5


def test_replication_marks_what_held_in_both_runs():
    keys = {"conventions": ["paper"] * 3, "method": ["elimination"] * 3,
            "criterion": ["O1", "O2", "O3"], "trials": [200] * 3}
    first = pd.DataFrame({**keys, "median difference (mm)": [-0.1, 0.0, -0.2], "verdict": [
        "better than random", "no significant difference", "better than random"]})
    second = pd.DataFrame({**keys, "median difference (mm)": [-0.1, 0.0, 0.0], "verdict": [
        "better than random", "no significant difference", "no significant difference"]})
    both = replication_table(first, second)
    assert both["replicated"].tolist() == ["yes", "null in both", "no"]


def test_replicate_needs_another_seed(tmp_path, capsys):
    assert main(["montecarlo", "--trials", "2", "--seed", "3", "--replicate", "3", "--out",
                 str(tmp_path / "mc")]) == 2
    assert "--replicate needs another root seed" in capsys.readouterr().err
