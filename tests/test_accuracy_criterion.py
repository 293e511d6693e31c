"""IA: poses chosen for the predicted pose error over a region (study.selection.accuracy)."""

import itertools
import json

import numpy as np
import pytest

from study.cli import main
from study.selection import Problem, select
from study.selection.accuracy import accuracy_design


def _problem(seed=0, n=12, rows=6, p=7, w=40):
    rng = np.random.default_rng(seed)
    return rng.normal(size=(n, rows, p)), rng.normal(size=(w, rows, p))


def _brute_mse(pool, region_weighted, subset):
    info = np.einsum("nrp,nrq->pq", pool[list(subset)], pool[list(subset)])
    cov = np.linalg.inv(info)
    return float(np.mean(np.einsum("wrp,pq,wrq->w", region_weighted, cov, region_weighted)))


def test_o5_of_the_transformed_blocks_is_one_over_the_predicted_mean_squared_error():
    pool, region = _problem()
    design = accuracy_design(pool, region, "mm", rotation_weight=2.0)
    rows = np.array([1.0] * 3 + [np.degrees(1.0) * 2.0] * 3)
    subset = np.arange(6)
    value, _ = Problem(design.blocks, "O5", "gram").value_of(subset)
    mse = _brute_mse(pool, region * rows[None, :, None], subset)
    assert 1.0 / value == pytest.approx(mse, rel=1e-9)
    assert design.rms_of(value) == pytest.approx(np.sqrt(mse), rel=1e-9)
    assert design.predicted(subset)[0] == pytest.approx(np.sqrt(mse), rel=1e-12)


def test_the_prediction_is_the_error_calibration_leaves_under_the_noise_model():
    """Monte Carlo of least squares with unit noise on the pool's rows: same mean error."""
    pool, region = _problem(1, n=10, rows=3, p=5)
    design = accuracy_design(pool, region, "m", rotation_weight=0.0)
    subset = np.arange(10)
    rng = np.random.default_rng(2)
    rows = pool.reshape(-1, 5)
    noise = rng.standard_normal((20000, rows.shape[0]))
    estimates = np.linalg.lstsq(rows, noise.T, rcond=None)[0].T          # (draws, p)
    errors = np.einsum("wrp,dp->dwr", region * 1000.0, estimates)       # m -> mm
    empirical = float(np.mean(np.sum(errors**2, axis=2)))
    assert design.predicted(subset)[0] ** 2 == pytest.approx(empirical, rel=0.03)


def test_ia_does_not_depend_on_the_parameters_scaling():
    pool, region = _problem(3)
    scale = np.array([1e-3, 1.0, 50.0, 2.0, 1e2, 0.1, 7.0])
    a = accuracy_design(pool, region)
    b = accuracy_design(pool * scale, region * scale)
    subset = np.arange(8)
    assert a.predicted(subset)[0] == pytest.approx(b.predicted(subset)[0], rel=1e-9)
    assert select(a.blocks, 6, "O5", "exchange", spectrum="gram").selected.tolist() == \
        select(b.blocks, 6, "O5", "exchange", spectrum="gram").selected.tolist()


@pytest.mark.parametrize("seed", range(4))
def test_exact_search_on_ia_returns_the_brute_force_optimum(seed):
    pool, region = _problem(10 + seed)
    design = accuracy_design(pool, region)
    best = min(itertools.combinations(range(12), 6),
               key=lambda s: _brute_mse(pool, design.region, s))
    found = select(design.blocks, 6, "O5", "exact", spectrum="gram", time_limit=30)
    assert found.info["exact"]
    assert sorted(found.selected.tolist()) == list(best)


def test_bad_designs_are_one_line():
    pool, region = _problem()
    with pytest.raises(ValueError, match="share rows and parameters"):
        accuracy_design(pool, region[:, :, :3])
    with pytest.raises(ValueError, match="rotation-weight must be >= 0"):
        accuracy_design(pool, region, rotation_weight=-1.0)
    with pytest.raises(ValueError, match="all zero"):
        accuracy_design(pool, np.zeros_like(region))
    bad = pool.copy()
    bad[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        accuracy_design(bad, region)


@pytest.fixture(scope="module")
def datasets(tmp_path_factory):
    root = tmp_path_factory.mktemp("ia")
    assert main(["simulate", "--scenario", "clean", "--poses", "30", "--verification", "0",
                 "--out", str(root / "platform")]) == 0
    pytest.importorskip("cmeel", reason="example-robot-data (the robots extra) is missing")
    assert main(["simulate", "--robot", "ur10", "--poses", "40", "--verification", "0",
                 "--out", str(root / "ur10")]) == 0
    return root


def test_select_by_ia_on_a_platform_and_a_serial_data_set(datasets, capsys, tmp_path):
    import pandas as pd

    capsys.readouterr()
    for name, k in (("platform", 12), ("ur10", 15)):
        assert main(["select", str(datasets / name), "-k", str(k), "--criterion", "IA",
                     "--search", "exchange", "--json"]) == 0
        out = json.loads(capsys.readouterr().out)
        assert out["criterion"] == "IA" and len(out["selected"]) == k
        assert 0 < out["predicted_rms_mm"] <= out["predicted_max_mm"]
        assert out["predicted_rms_bound_mm"] <= out["predicted_rms_mm"] * (1 + 1e-9)
    # a region of the user's: the UR10's first five poses' joint values
    from sim.dataset import load_dataset

    columns = list(load_dataset(datasets / "ur10").robot.reading_columns)
    poses = pd.read_csv(datasets / "ur10" / "poses.csv")
    poses[columns].head(5).to_csv(tmp_path / "task.csv", index=False)
    assert main(["select", str(datasets / "ur10"), "-k", "15", "--criterion", "IA",
                 "--region", str(tmp_path / "task.csv"), "--rotation-weight", "0"]) == 0
    text = capsys.readouterr().out
    assert "the 5 joint values of" in text and "1 deg weighs 0 mm" in text


@pytest.mark.parametrize(("extra", "message"), [
    (["--conventions", "raw"], "does not depend on the index conventions"),
    (["--length-unit", "m"], "drop --length-unit"),
    (["--region", "{missing}.csv"], "missing.csv not found"),
    (["--rotation-weight", "-2"], "rotation-weight must be >= 0"),
])
def test_ia_refuses_what_does_not_apply_in_one_line(datasets, capsys, tmp_path, extra,
                                                    message):
    capsys.readouterr()
    extra = [e.replace("{missing}", str(tmp_path / "missing")) for e in extra]
    assert main(["select", str(datasets / "platform"), "-k", "12", "--criterion", "IA",
                 *extra]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def test_a_platform_task_region_is_read_as_the_data_set_reads_joints(datasets, capsys,
                                                                      tmp_path):
    """The workspace grid written out as a region file gives the default region's choice."""
    import pandas as pd

    from study.calibration.accuracy import workspace_grid

    grid = pd.DataFrame(np.degrees(workspace_grid()), columns=["j1_deg", "j2_deg", "j4_deg",
                                                               "j5_deg"])
    grid.to_csv(tmp_path / "grid.csv", index=False)
    grid.head(40).to_csv(tmp_path / "corner.csv", index=False)
    runs = {}
    for name, extra in (("default", []), ("grid", ["--region", str(tmp_path / "grid.csv")]),
                        ("corner", ["--region", str(tmp_path / "corner.csv")])):
        capsys.readouterr()
        assert main(["select", str(datasets / "platform"), "-k", "12", "--criterion", "IA",
                     "--search", "exchange", "--json", *extra]) == 0
        runs[name] = json.loads(capsys.readouterr().out)
    assert runs["grid"]["selected"] == runs["default"]["selected"]
    assert np.isclose(runs["grid"]["predicted_rms_mm"], runs["default"]["predicted_rms_mm"],
                      rtol=1e-9)
    assert runs["grid"]["region"].startswith("the 1296 joint values of")
    assert runs["corner"]["predicted_rms_mm"] != runs["default"]["predicted_rms_mm"]
    grid.iloc[[3], 1] = 50.0                                   # J2 beyond its 45 deg
    grid.to_csv(tmp_path / "outside.csv", index=False)
    assert main(["select", str(datasets / "platform"), "-k", "12", "--criterion", "IA",
                 "--region", str(tmp_path / "outside.csv")]) == 2
    err = capsys.readouterr().err
    assert "row 5 (the header is row 1): joint 'j2'" in err and err.count("\n") == 1


def test_region_options_without_ia_are_refused(datasets, capsys):
    assert main(["select", str(datasets / "platform"), "-k", "12", "--rotation-weight",
                 "1"]) == 2
    assert "belong to --criterion IA" in capsys.readouterr().err


@pytest.mark.parametrize("robot", [None, "ur10"])
def test_monte_carlo_trials_select_by_ia_under_every_convention(robot):
    """IA's rows: one search per trial, repeated under each convention's label."""
    from study.experiments.trials import TrialSpec, run_trial
    from study.experiments.worlds import RobotSpec
    from study.identification.conventions import get_conventions

    spec_robot = None
    if robot is not None:
        pytest.importorskip("cmeel", reason="example-robot-data (the robots extra) is missing")
        from sim.serial.examples import example_robot

        path, base, tool = example_robot(robot)
        spec_robot = RobotSpec(str(path), base, tool)
    spec = TrialSpec(scenario="clean", pool=14 if robot else 12, k=10 if robot else 8,
                     verification=10, criteria=("O1", "IA"),
                     searches=("elimination", "exhaustive"), robot=spec_robot,
                     conventions=(get_conventions("paper"), get_conventions("weighted")))
    spec.check()
    rows = run_trial(0, 3, spec)
    ia = [r for r in rows if r["criterion"] == "IA"]
    assert {r["conventions"] for r in ia} == {"paper", "weighted"} and len(ia) == 4
    by = {(r["conventions"], r["method"]): r for r in ia}
    for conv in ("paper", "weighted"):      # exhaustive is optimal for IA's own prediction
        assert by[(conv, "exhaustive")]["criterion_value"] <= by[(conv, "elimination")][
            "criterion_value"] + 1e-12
        assert by[(conv, "exhaustive")]["criterion_value"] == by[("paper", "exhaustive")][
            "criterion_value"]
    assert all(np.isfinite(r["true_translation_mm"]) for r in ia)


def test_versus_table_pairs_ia_with_each_index_per_trial():
    import pandas as pd

    from study.experiments.statistics import versus_table

    rng = np.random.default_rng(0)
    rows = []
    for trial in range(30):
        base = 1.0 + rng.random()
        rows.append({"trial": trial, "conventions": "-", "method": "random selection",
                     "criterion": "-", "true_translation_mm": base})
        ia = base - 0.1 - 0.01 * rng.random()
        for criterion, value in (("IA", ia), ("O1", base),
                                 ("O2", ia + (0.05 if trial % 2 else -0.05))):
            rows.append({"trial": trial, "conventions": "paper", "method": "exhaustive",
                         "criterion": criterion, "true_translation_mm": value})
    table = versus_table(pd.DataFrame(rows))
    by = table.set_index("criterion")
    assert list(by.index) == ["O1", "O2"] and (by["trials"] == 30).all()
    assert by.loc["O1", "verdict"] == "IA better" and by.loc["O1", "IA better (%)"] == 100
    assert by.loc["O2", "verdict"] == "no significant difference"
    assert versus_table(pd.DataFrame(rows).query("criterion != 'IA'")).empty


def test_montecarlo_with_ia_writes_the_comparison_with_each_index(tmp_path, capsys):
    import pandas as pd

    out = tmp_path / "mc"
    assert main(["montecarlo", "--scenario", "clean", "--trials", "3", "--workers", "1",
                 "--searches", "elimination", "--criteria", "O1,IA", "--replicate", "5",
                 "--out", str(out)]) == 0
    assert (out / "versus_IA.csv").exists()
    assert "beat each index" in (out / "summary.md").read_text()
    both = pd.read_csv(out / "replication_versus_IA.csv")
    assert list(both["criterion"]) == ["O1"] and "replicated" in both
    assert "IA against each criterion" in (out / "replication.md").read_text()
