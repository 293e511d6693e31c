import json

import numpy as np
import pandas as pd
import pytest

from sim.dataset import encoder_angles, measured_poses
from study.calibration import calibrate
from study.cli import main
from study.experiments.protocol import CaseSpec, ProtocolConfig, run_protocol
from study.identification.indices import CRITERIA, criterion_value
from study.reporting.report import write_report
from study.reporting.tables import build_tables

SMALL = ProtocolConfig(seed=3, cases=(CaseSpec("A", 10, 6, True), CaseSpec("B", 14, 8)),
                       verification=20, random_subsets=3, random_trials=2,
                       random_iterations=(3, 5))


@pytest.fixture(scope="module")
def study():
    return run_protocol(SMALL)


@pytest.fixture(scope="module")
def written(study, tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    from study.experiments.population import PopulationSpec, run_population

    rows = run_population(PopulationSpec(), 2, seed=40)
    info = write_report(study, out, "test", population=rows, figures=True, render=False)
    return out, info


def table(out, number):
    return pd.read_csv(out / f"table{number:02d}.csv")


def test_outputs_exist(written):
    out, _info = written
    for name in ("report.md", "summary.json", "pools_3d.png", "elimination_traces.png",
                 "error_distributions.png", *[f"table{n:02d}.csv" for n in range(1, 23)]):
        assert (out / name).exists(), name
    summary = json.loads((out / "summary.json").read_text())
    a = summary["calibration_full_pool_case_a"]
    assert set(a["translation_mm"]) == {"initial", "final", "verification"}
    assert set(a["rotation_deg"]) == {"initial", "final", "verification"}
    assert set(summary["elimination_equals_exhaustive"]) == set(CRITERIA)
    assert summary["conventions"] == {"name": "paper", "length_unit": "m", "spectrum": "gram",
                                      "row_weighting": "none", "column_scaling": "none"}
    for key in ("indices_full_pool", "paper_indices_full_pool", "elimination_ratio",
                "paper_elimination_ratio"):
        assert set(summary[key]["case_a"]) == set(CRITERIA), key
    assert summary["paper_indices_full_pool"]["case_b"]["O1"] == 3.183
    assert isinstance(summary["uninformative_criteria"]["case_a"], list)
    v = summary["calibration_vs_paper"]
    assert v["n"] == 2 * (4 + 5) * 6 and 0 <= v["within_30_percent"] <= 1
    assert 0 < v["median_ratio"] < 10
    text = (out / "report.md").read_text()
    assert "## Table 1: Baseline Criterion Results (6 out of 10 Poses)" in text
    assert "Index conventions" in text and "Command: `test`" in text


def test_index_tables_match_the_selections(study, written):
    out, _ = written
    case = study.cases[0]
    blocks = case.blocks.blocks
    spectrum = study.config.conventions.spectrum
    t2, t5 = table(out, 2), table(out, 5)
    for i, c in enumerate(CRITERIA):
        chosen = case.elimination[c].selected
        final = criterion_value(blocks[chosen], c, spectrum)
        assert t2.loc[i, "Final value"] == pytest.approx(final, rel=1e-9)
        initial = criterion_value(blocks, c, spectrum)
        assert t2.loc[i, "Initial value"] == pytest.approx(initial, rel=1e-9)
        best = case.exhaustive[c].selected
        assert t5.loc[i, "Final value"] == pytest.approx(criterion_value(blocks[best], c, spectrum),
                                                         rel=1e-9)
        assert t5.loc[i, "Final value"] >= t2.loc[i, "Final value"] * (1 - 1e-12)
        assert t5.iloc[i, 1] == pytest.approx(criterion_value(blocks[:6], c, spectrum), rel=1e-9)
    t1 = table(out, 1)
    np.testing.assert_allclose(t1["Average"], np.nanmean(case.baseline_values, axis=0))


def test_pose_tables_are_one_based_and_ordered(study, written):
    out, info = written
    case = study.cases[0]
    t6, t7 = table(out, 6), table(out, 7)
    for i, c in enumerate(CRITERIA):
        assert t6.iloc[i, 1:].tolist() == [p + 1 for p in case.elimination[c].order]
        removed = sorted(set(range(10)) - set(case.exhaustive[c].selected.tolist()))
        assert t7.iloc[i, 1:].tolist() == [p + 1 for p in removed]
        same = np.array_equal(case.elimination[c].selected, case.exhaustive[c].selected)
        assert info["elimination_equals_exhaustive"][c] == same


def test_calibration_tables_match_a_fresh_calibration(study, written):
    out, _ = written
    case = study.cases[0]
    result = calibrate(encoder_angles(case.pool), measured_poses(case.pool),
                       objective=study.config.objective)
    t8 = table(out, 8)
    assert t8.loc[0, "Transl. final (mm)"] == pytest.approx(result.final.translation_mm,
                                                            rel=1e-9)
    assert t8.loc[0, "Rot. initial (deg)"] == pytest.approx(result.initial.rotation_deg,
                                                            rel=1e-9)
    random = [r.flat()["translation_verification_mm"] for r in case.calibrations
              if r.method == "random"]
    assert t8.loc[1, "Transl. verification (mm)"] == pytest.approx(np.mean(random))
    assert t8.loc[2, "Transl. verification (mm)"] == pytest.approx(np.std(random, ddof=1))


def test_same_seed_same_tables(study):
    again = run_protocol(SMALL)
    for first, second in zip(build_tables(study), build_tables(again), strict=True):
        a = first.frame.drop(columns=[c for c in first.frame.columns if "Time" in str(c)])
        b = second.frame.drop(columns=[c for c in second.frame.columns if "Time" in str(c)])
        if first.number == 20:                           # paper comparison holds times
            a, b = a[a["Quantity"] != "time (s)"], b[b["Quantity"] != "time (s)"]
        pd.testing.assert_frame_equal(a, b)


def test_cli_reproduce_default_protocol(tmp_path, capsys):
    assert main(["reproduce", "--out", str(tmp_path), "--no-figures", "--no-spread"]) == 0
    text = capsys.readouterr().out
    assert "case A, full set of 20" in text and "total" in text
    summary = json.loads((tmp_path / "summary.json").read_text())
    ratios = summary["paper_ratio_case_a_full_set"]
    assert summary["within_25_percent_of_paper"] == all(abs(r - 1) <= 0.25
                                                        for r in ratios.values())
    assert main(["reproduce", "--scenario", "nope", "--out", str(tmp_path)]) == 2


def test_exact_optimum_is_proved_and_bounds_every_search(study, written):
    _out, info = written
    case_a = next(c for c in study.cases if c.spec.name == "A")
    for case in study.cases:
        for c, result in case.exact.items():
            assert result.info["exact"], (case.spec.name, c)
            for name in ("elimination", "greedy", "exchange"):
                assert getattr(case, name)[c].value <= result.value * (1 + 1e-9)
            assert result.value <= case.bounds[c] * (1 + 1e-9)
    for c, result in case_a.exact.items():          # case A also has exhaustive search
        assert np.array_equal(result.selected, case_a.exhaustive[c].selected)
    stored = info["exact_optimum"]["B"]["O1"]
    assert stored["proved_optimal"] and stored["elimination_below_optimum"] >= -1e-9


def test_population_block_summarises_its_robots(written):
    import json

    import numpy as np

    from study.experiments.population import FINDINGS, TABLE8

    out, info = written
    pop = info["population"]
    assert pop == json.loads((out / "summary.json").read_text())["population"]
    assert pop["n_robots"] == 2 and pop["seeds"] == [41, 42]
    robots = table(out, 23)
    assert robots["seed"].tolist() == [41, 42]
    for key, _, _ in TABLE8:
        entry = pop["table8"][key]
        label = [c for c in robots.columns if c.split(" (")[0].lower().replace(
            "transl.", "translation").replace("rot.", "rotation").replace(" ", "_")
            == key.rsplit("_", 1)[0]]
        assert len(label) == 1, key
        assert np.isclose(entry["median"], robots[label[0]].median())
        assert entry["p05"] <= entry["median"] <= entry["p95"]
        assert entry["paper_percentile"] in (0.0, 25.0, 50.0, 75.0, 100.0)
    assert set(pop["qualitative"]) == set(FINDINGS)
    for key, share in pop["qualitative"].items():
        assert share == robots[key].mean()


def test_findings_and_percentiles_on_made_up_robots():
    from study.experiments.population import findings_of, percentile_of, summarise

    assert percentile_of([1.0, 2.0, 3.0, 4.0], 2.0) == 37.5        # a tie counts half
    assert percentile_of([1.0, 2.0], 5.0) == 100.0
    row = {"seed": 1, "translation_initial_mm": 25.0, "translation_final_mm": 6.0,
           "translation_verification_mm": 7.0, "rotation_initial_deg": 2.0,
           "rotation_final_deg": 1.2, "rotation_verification_deg": 1.0,
           "A_true_translation_mm": 5.0, "A_true_rotation_deg": 1.0,
           "A_full_verification_mm": 7.0, "B_full_verification_mm": 8.0,
           "A_random_mean_mm": 7.5, "A_random_sd_mm": 0.1, "B_random_mean_mm": 7.0,
           "B_random_sd_mm": 1.0, "stat108_median_ratio": 1.0,
           "stat108_within_25_percent": 0.5, "stat108_within_30_percent": 0.6}
    for i, c in enumerate(("O1", "O2", "O3", "O4", "O5")):
        row[f"A_{c}_elimination_equals_exhaustive"] = c != "O2"
        row[f"A_{c}_verification_mm"] = 7.4 - 0.1 * i      # O5 lowest, 7.0 < 7.5 - 0.19
        row[f"B_{c}_verification_mm"] = 7.5 + (c == "O3") * -0.4
    held = findings_of(row)
    assert not held["A_elimination_equals_exhaustive"]
    assert not held["A_no_criterion_better_than_random"]         # O4, O5 below the bound
    assert held["B_no_criterion_better_than_random"]
    assert held["A_criteria_below_random_average"]
    assert held["B_criteria_not_below_random_average"]
    assert held["B_full_set_above_random_average"]
    assert held["A_O5_lowest_verification"] and held["B_O3_lowest_verification"]
    assert held["A_verification_above_final_translation"]
    assert not held["A_verification_above_final_rotation"]
    summary = summarise([row, {**row, "seed": 2, "translation_final_mm": 7.0}])
    assert summary["table8"]["translation_final_mm"]["paper_percentile"] == 50.0
    assert summary["elimination_equals_exhaustive"]["O2"] == 0.0
    with pytest.raises(ValueError, match="at least one robot"):
        summarise([])


@pytest.mark.parametrize(("argv", "message"), [
    (["--robots", "-1"], "--robots must be between 0"),
    (["--no-spread", "--robots", "3"], "--no-spread contradicts --robots"),
])
def test_bad_population_options_are_one_line_errors(tmp_path, capsys, argv, message):
    assert main(["reproduce", "--out", str(tmp_path / "r"), "--no-figures", *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert not (tmp_path / "r").exists()


def test_population_rows_are_the_same_locally_in_processes_and_on_dask():
    from study.experiments.population import PopulationSpec, run_population

    distributed = pytest.importorskip("distributed")
    spec = PopulationSpec()
    here = run_population(spec, 2, seed=60)
    processes = run_population(spec, 2, seed=60, workers=2)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as cluster:
        on_dask = run_population(spec, 2, seed=60, dask=cluster.scheduler_address)
    assert [r["seed"] for r in here] == [61, 62]
    assert here == processes == on_dask
