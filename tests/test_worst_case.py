"""GA: poses chosen for the predicted worst pose error over a region (selection/worst_case)."""

import itertools
import json

import numpy as np
import pytest

from study.cli import main
from study.selection import select
from study.selection.accuracy import accuracy_design
from study.selection.worst_case import WorstCase
from study.selection.worst_case_search import select_worst_case


def _design(seed=0, n=12, rows=6, p=7, w=40, rotation_weight=1.0):
    rng = np.random.default_rng(seed)
    pool, region = rng.normal(size=(n, rows, p)), rng.normal(size=(w, rows, p))
    return pool, region, accuracy_design(pool, region, "mm", rotation_weight)


def _brute_errors(pool, region, subset, rotation_weight=1.0):
    """Each region pose's predicted squared error (mm^2), from the untransformed blocks."""
    rows = np.array([1.0] * 3 + [np.degrees(1.0) * rotation_weight] * 3)[:pool.shape[1]]
    weighted = region * rows[None, :, None]
    info = np.einsum("nrp,nrq->pq", pool[list(subset)], pool[list(subset)])
    return np.einsum("wrp,pq,wrq->w", weighted, np.linalg.inv(info), weighted)


def test_the_errors_are_the_predicted_squared_pose_errors_at_each_region_pose():
    pool, region, design = _design(rotation_weight=2.0)
    subset = np.arange(6)
    errors = WorstCase(design).errors(subset)
    np.testing.assert_allclose(errors, _brute_errors(pool, region, subset, 2.0), rtol=1e-9)
    value, rank = WorstCase(design).value_of(subset)
    assert rank == 7 and 1.0 / value == pytest.approx(errors.max(), rel=1e-12)
    assert np.sqrt(errors.max()) == pytest.approx(design.predicted(subset)[1], rel=1e-9)


@pytest.mark.parametrize("sign", [+1.0, -1.0])
def test_the_woodbury_updates_equal_direct_evaluation(sign):
    _, _, design = _design(1, n=14)
    problem = WorstCase(design)
    subset = np.arange(8)
    candidates = np.arange(8, 14) if sign > 0 else subset
    updated = problem.updated_worst(problem.inverse(subset), problem.errors(subset),
                                    candidates, sign)
    direct = [problem.errors(np.append(subset, c) if sign > 0 else np.delete(subset, i)).max()
              for i, c in enumerate(candidates)]
    np.testing.assert_allclose(updated, direct, rtol=1e-9)


def test_a_removal_that_leaves_the_set_singular_is_infinite():
    _, _, design = _design(2, n=6, rows=3, p=6)
    problem = WorstCase(design)
    subset = np.arange(2)                   # 6 rows for 6 parameters: any removal is singular
    worst = problem.updated_worst(problem.inverse(subset), problem.errors(subset), subset, -1.0)
    assert np.all(np.isinf(worst))
    assert problem.value_of(subset[:1]) == (0.0, 3)


@pytest.mark.parametrize("seed", range(4))
def test_exhaustive_is_the_brute_force_optimum_and_every_bound_holds(seed):
    pool, region, design = _design(seed, n=11, p=6)
    k = 5
    brute = {s: _brute_errors(pool, region, s).max() for s in
             itertools.combinations(range(11), k)}
    best = min(brute, key=brute.get)
    found = select_worst_case(design, k, "exhaustive")
    assert tuple(found.selected) == best and found.gap == 0.0
    assert 1.0 / found.value == pytest.approx(brute[best], rel=1e-9)
    for search in ("exchange", "elimination", "random"):
        result = select_worst_case(design, k, search, rng=np.random.default_rng(seed))
        assert result.criterion == "GA" and len(result.selected) == k
        assert result.value <= found.value * (1 + 1e-12)
        assert 1.0 / result.value == pytest.approx(brute[tuple(result.selected)], rel=1e-9)
        assert result.bound >= found.value * (1 - 1e-9)        # IA's bound bounds GA's


@pytest.mark.parametrize("seed", range(3))
def test_the_weighted_bound_holds_and_is_tighter_than_ias(seed):
    from study.selection.worst_case_bound import worst_case_bound

    _, _, design = _design(seed, n=11, p=6, w=60)
    problem = WorstCase(design)
    optimum = select_worst_case(design, 5, "exhaustive").value
    bound, info = worst_case_bound(problem, 5)
    assert optimum * (1 - 1e-9) <= bound < info["uniform_bound"]
    assert info["uniform_bound"] == pytest.approx(
        select(design.blocks, 5, "O5", "exchange", spectrum="gram").bound, rel=1e-9)
    assert 2 <= info["weightings"] <= 60


def test_exchange_is_never_worse_than_ia_by_the_worst_error():
    for seed in range(5):
        _, _, design = _design(seed, n=16)
        ia = select(design.blocks, 7, "O5", "exchange", spectrum="gram")
        ga = select_worst_case(design, 7, "exchange")
        problem = WorstCase(design)
        assert ga.value >= problem.value_of(ia.selected)[0] * (1 - 1e-12)
        assert ga.info["runs"] == 2 and np.all(np.diff(ga.trace) >= 0)


def test_ga_does_not_depend_on_the_parameters_scaling():
    pool, region, a = _design(3)
    scale = np.array([1e-3, 1.0, 50.0, 2.0, 1e2, 0.1, 7.0])
    b = accuracy_design(pool * scale, region * scale)
    ra, rb = (select_worst_case(d, 6, "exchange") for d in (a, b))
    assert ra.selected.tolist() == rb.selected.tolist()
    assert ra.value == pytest.approx(rb.value, rel=1e-8)


def test_the_same_seed_gives_the_same_choice():
    _, _, design = _design(4, n=20)
    for search, options in (("random", {}), ("exchange", {"starts": 3})):
        a, b = (select_worst_case(design, 8, search, rng=np.random.default_rng(9), **options)
                for _ in range(2))
        assert a.selected.tolist() == b.selected.tolist() and a.value == b.value


@pytest.mark.parametrize(("call", "message"), [
    (lambda d: select_worst_case(d, 6, "greedy"), "not 'greedy'"),
    (lambda d: select_worst_case(d, 6, "exact"), "not 'exact'"),
    (lambda d: select_worst_case(d, 13, "exchange"), "larger than the pool"),
    (lambda d: select_worst_case(d, 1, "exchange"), "GA needs k >= 2"),
    (lambda d: select_worst_case(d, 6, "exchange", starts=3), "seeded Generator"),
    (lambda d: select_worst_case(d, 6, "random"), "seeded numpy Generator"),
    (lambda d: select_worst_case(d, 6, "exhaustive", max_subsets=10), "limit 10"),
    (lambda d: select_worst_case(d, 6, "exchange", start="best"), "unknown exchange start"),
])
def test_bad_requests_are_one_line(call, message):
    _, _, design = _design()
    with pytest.raises(ValueError, match=message) as info:
        call(design)
    assert "\n" not in str(info.value)


def test_rms_worst_is_the_largest_combined_pose_error():
    from study.calibration.residuals import rms_of

    rng = np.random.default_rng(0)
    errors = rng.normal(size=(50, 6)) * [1, 1, 1, 0.01, 0.01, 0.01]
    combined = np.sum(errors[:, :3] ** 2, 1) * 1e6 + np.sum(np.degrees(errors[:, 3:]) ** 2, 1)
    rms = rms_of(errors, 1000.0)
    assert rms.worst_mm == pytest.approx(np.sqrt(combined.max()), rel=1e-12)
    assert set(rms.to_dict()) == {"translation_mm", "rotation_deg"}
    assert rms_of(errors[:, :3]).worst_mm == pytest.approx(
        np.sqrt(np.max(np.sum(errors[:, :3] ** 2, 1))), rel=1e-12)


@pytest.fixture(scope="module")
def datasets(tmp_path_factory):
    root = tmp_path_factory.mktemp("ga")
    assert main(["simulate", "--scenario", "clean", "--poses", "24", "--verification", "0",
                 "--out", str(root / "platform")]) == 0
    pytest.importorskip("cmeel", reason="example-robot-data (the robots extra) is missing")
    assert main(["simulate", "--robot", "ur10", "--poses", "40", "--verification", "0",
                 "--out", str(root / "ur10")]) == 0
    return root


def test_select_by_ga_on_a_platform_and_a_serial_data_set(datasets, capsys):
    from study.selection.accuracy import dataset_design

    capsys.readouterr()
    for name, k in (("platform", 10), ("ur10", 15)):
        worst = {}
        for criterion in ("IA", "GA"):
            assert main(["select", str(datasets / name), "-k", str(k), "--criterion",
                         criterion, "--search", "exchange", "--json"]) == 0
            out = json.loads(capsys.readouterr().out)
            worst[criterion] = out["predicted_max_mm"]
        assert out["criterion"] == "GA" and len(out["selected"]) == k
        design, _ = dataset_design(str(datasets / name))
        assert out["predicted_max_mm"] == pytest.approx(design.predicted(out["selected"])[1],
                                                        rel=1e-9)
        assert out["predicted_max_bound_mm"] <= out["predicted_max_mm"]
        assert worst["GA"] <= worst["IA"] * (1 + 1e-12)


@pytest.mark.parametrize(("extra", "message"), [
    (["--search", "exact"], "not exact"),
    (["--search", "greedy"], "not greedy"),
    (["--conventions", "raw"], "does not depend on the index conventions"),
])
def test_ga_refuses_what_does_not_apply_in_one_line(datasets, capsys, extra, message):
    capsys.readouterr()
    assert main(["select", str(datasets / "platform"), "-k", "10", "--criterion", "GA",
                 *extra]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def test_monte_carlo_trials_select_by_ga_and_score_the_true_worst_error():
    from study.experiments.trials import TrialSpec, run_trial

    spec = TrialSpec(scenario="clean", pool=12, k=8, verification=10,
                     criteria=("O1", "IA", "GA"), searches=("elimination", "exchange"))
    spec.check()
    rows = run_trial(0, 3, spec)
    ga = [r for r in rows if r["criterion"] == "GA"]
    assert [r["method"] for r in ga] == ["elimination", "exchange"]
    assert all(np.isfinite(r["true_worst_mm"]) and r["true_worst_mm"] >= r[
        "true_translation_mm"] for r in rows if r["identifiable"])
    ia = {r["method"]: r for r in rows if r["criterion"] == "IA"}
    assert ga[1]["criterion_value"] > 0 and ia["exchange"]["criterion_value"] > 0
    with pytest.raises(ValueError, match="GA is searched by") as info:
        TrialSpec(scenario="clean", pool=12, k=8, criteria=("GA",),
                  searches=("exhaustive",)).check()
    assert "\n" not in str(info.value)


def test_montecarlo_with_ga_writes_the_comparison_on_the_true_worst_error(tmp_path):
    import pandas as pd

    out = tmp_path / "mc"
    assert main(["montecarlo", "--scenario", "clean", "--trials", "3", "--workers", "1",
                 "--searches", "elimination", "--criteria", "O1,GA", "--replicate", "5",
                 "--out", str(out)]) == 0
    versus = pd.read_csv(out / "versus_GA.csv")
    assert list(versus["criterion"]) == ["O1"] and "GA better (%)" in versus
    summary = (out / "summary.md").read_text()
    assert "predicted worst error (GA)" in summary and "true worst pose error" in summary
    trials = pd.read_csv(out / "trials.csv")
    assert "true_worst_mm" in trials and not (out / "versus_IA.csv").exists()
    # the answer on the worst error pairs each selection with random on true_worst_mm
    worst = pd.read_csv(out / "answer_worst.csv")
    assert sorted(worst["criterion"]) == ["GA", "O1"] and (worst["trials"] == 3).all()
    base = trials[trials["method"] == "random selection"].set_index("trial")["true_worst_mm"]
    ga = trials[trials["criterion"] == "GA"].set_index("trial")["true_worst_mm"]
    assert float(worst.set_index("criterion").loc["GA", "median difference (mm)"]) == \
        pytest.approx(float(np.median(ga - base)), rel=1e-5)
    assert "replicated" in pd.read_csv(out / "replication_worst.csv")
    assert "true worst pose error" in (out / "replication.md").read_text()


def test_a_region_that_misses_parameter_directions_is_named_not_the_pool():
    """Two region poses (12 rows) for 14 parameters: the pool is full rank, the region
    is what the rank test trips on, and the one-line error says so (IA's and GA's)."""
    rng = np.random.default_rng(5)
    pool, region = rng.normal(size=(12, 6, 14)), rng.normal(size=(2, 6, 14))
    with pytest.raises(ValueError, match="region's 2 poses see only 12 of the 14") as info:
        accuracy_design(pool, region)
    assert "\n" not in str(info.value) and "covers the workspace" in str(info.value)
    design = accuracy_design(pool, rng.normal(size=(3, 6, 14)))     # 18 rows: covered
    assert select_worst_case(design, 5, "exchange").value > 0


@pytest.mark.parametrize("env_id", ["posecal/PoseSelection-v1", "posecal/ActivePose-v1"])
def test_the_envs_refuse_ga_in_one_line_naming_what_offers_it(env_id):
    import gymnasium as gym

    import study.env  # noqa: F401  (registers the envs)

    with pytest.raises(ValueError, match="offered by select, plan and montecarlo") as info:
        gym.make(env_id, criterion="ga")
    assert "\n" not in str(info.value)
