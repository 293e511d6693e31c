"""Index conventions, the calibration objective, joint-side encoders and honest stds."""

import json

import numpy as np
import pytest

from sim.dataset import encoder_angles, measured_poses
from sim.parameters import get_model
from sim.scenarios import get_scenario
from sim.simulate import measure_poses, simulate, simulate_pools, spread_joint_angles
from study.calibration import calibrate
from study.cli import main
from study.experiments import paper_values
from study.experiments.montecarlo import run_study
from study.experiments.trials import TrialSpec
from study.experiments.zscores import zscore_check
from study.identification.conventions import PRESETS, Conventions, get_conventions, parse_presets
from study.identification.indices import CRITERIA, all_criteria
from study.identification.jacobian import identification_jacobian


@pytest.fixture(scope="module")
def q20():
    return spread_joint_angles(20, np.random.default_rng(4))


def test_presets_and_overrides():
    assert PRESETS["paper"] == Conventions("m", "gram", "none", "none")
    assert PRESETS["raw"] == Conventions("mm", "singular", "none", "none")
    assert get_conventions("raw", spectrum="gram").name == "custom"
    assert get_conventions("raw", spectrum="gram").label == "mm/gram/none/none"
    assert get_conventions().to_dict() == {"name": "paper", "length_unit": "m",
                                           "spectrum": "gram", "row_weighting": "none",
                                           "column_scaling": "none"}
    assert parse_presets("paper, raw") == [PRESETS["paper"], PRESETS["raw"]]
    with pytest.raises(ValueError, match="more than once"):
        parse_presets("paper,raw,paper")
    with pytest.raises(ValueError, match="unknown conventions preset 'metric'"):
        get_conventions("metric")
    with pytest.raises(ValueError, match="unknown length unit 'cm'"):
        Conventions(length_unit="cm")


def test_metres_convert_rows_and_columns(q20):
    mm = identification_jacobian(q20).blocks
    m = get_conventions("paper").blocks(q20).blocks
    length = np.array([s.kind == "length" for s in get_model("paper18").specs])
    assert np.allclose(m[:, :3][:, :, length], mm[:, :3][:, :, length])          # m/m = mm/mm
    assert np.allclose(m[:, :3][:, :, ~length], mm[:, :3][:, :, ~length] / 1000)  # m/rad
    assert np.allclose(m[:, 3:][:, :, length], mm[:, 3:][:, :, length] * 1000)    # rad/m
    assert np.allclose(m[:, 3:][:, :, ~length], mm[:, 3:][:, :, ~length])


def test_weighted_preset_does_not_depend_on_the_unit(q20):
    m = get_conventions("weighted").blocks(q20).blocks
    mm = get_conventions("weighted", length_unit="mm").blocks(q20).blocks
    assert np.allclose(m, mm, rtol=1e-12, atol=0)


def test_paper_conventions_reproduce_table_1_and_raw_makes_o3_constant():
    """Seed 0, case A pool: within x1.5 of the paper's Table 1 in metres + gram; in mm +
    singular O3 hardly varies over random subsets (a constant marker-body rotation)."""
    (pool,), _ = simulate_pools("paper", [20], 0)
    q = encoder_angles(pool)
    paper = paper_values.INDEX_TABLES[1]
    values, _ = all_criteria(get_conventions("paper").blocks(q).blocks, "gram")
    for c in CRITERIA:
        assert 1 / 1.5 <= values[c] / paper[c]["full"] <= 1.5, (c, values[c])
    rng = np.random.default_rng(0)
    subsets = [rng.choice(20, 15, replace=False) for _ in range(20)]
    for preset, informative in (("raw", False), ("paper", True)):
        conv = get_conventions(preset)
        blocks = conv.blocks(q).blocks
        o3 = np.array([all_criteria(blocks[s], conv.spectrum)[0]["O3"] for s in subsets])
        assert (o3.std() / o3.mean() > 0.01) == informative, (preset, o3.std() / o3.mean())


def test_unweighted_objective_recovers_noise_free_truth():
    data = simulate("clean", 15, 0, seed=2, noise_scale=0.0)
    q, T = encoder_angles(data.poses), measured_poses(data.poses)
    result = calibrate(q, T, objective="unweighted")
    from study.calibration.accuracy import truth_from_record

    true = truth_from_record(data.truth).params.to_vector("paper18")
    assert result.objective == "unweighted" and result.converged
    assert np.max(np.abs(result.x - true)) < 1e-8
    with pytest.raises(ValueError, match="unknown objective 'l1'"):
        calibrate(q, T, objective="l1")
    with pytest.raises(ValueError, match="takes no weights"):
        calibrate(q, T, objective="unweighted", weights=(0.1, 0.1))


def test_paper_encoders_read_the_settled_joint_angles():
    """The encoders sit on the joints: reading = settled angle - offset + eccentricity."""
    from sim.placement import Mechanism

    sc = get_scenario("paper")
    rng = np.random.default_rng(3)
    truth = sc.sample_truth(rng)
    mechanism = Mechanism(truth, sc.model_options)
    commanded = spread_joint_angles(24, rng)
    got = measure_poses(mechanism, sc, commanded, np.random.default_rng(1), noise_scale=0.0)
    assert got.theta.shape[0] > 10
    ecc = np.radians(sc.encoder.eccentricity_deg) * np.sin(got.theta)
    assert np.allclose(got.readings, got.theta - truth.offsets + ecc, atol=1e-12)
    # the settled angles differ from the commands (the servo corrects what the wires leave)
    # but are what the encoders report, so no deflection enters as an unmodelled error
    assert not np.allclose(got.theta, commanded[:got.theta.shape[0]], atol=0)


def test_reported_std_is_honest_at_15_poses():
    """60 robots: the previous s^2 (J^T W J)^-1 with six estimated sigmas gave mean z^2 1.27
    here (coverage 92 %); the t-corrected group-wise sandwich is within the band."""
    check = zscore_check(15, range(1000, 1060), "paper18")
    assert 0.85 <= check.mean_z2 <= 1.15, check.mean_z2
    assert 0.92 <= check.coverage_95 <= 0.975, check.coverage_95
    assert check.ks_p > 0.001


def test_montecarlo_rows_per_convention_share_the_baseline(tmp_path):
    spec = TrialSpec(scenario="clean", pool=10, k=6, verification=20, criteria=("O1",),
                     searches=("elimination",), grid_points=3,
                     conventions=(PRESETS["paper"], PRESETS["raw"]))
    table = run_study(spec, 2, seed=1, out=tmp_path / "mc", workers=1).table
    assert sorted(set(table["conventions"])) == ["-", "paper", "raw"]
    assert (table["method"] == "random selection").sum() == 2       # one baseline per trial
    assert len(table) == 2 * (1 + 2)
    with pytest.raises(ValueError, match="conventions repeat"):
        TrialSpec(conventions=(PRESETS["raw"], PRESETS["raw"])).check()


def test_cli_conventions_options(tmp_path, capsys):
    from sim.dataset import write_dataset

    write_dataset(simulate("clean", 20, 0, seed=1), tmp_path / "ds")
    assert main(["select", str(tmp_path / "ds"), "-k", "15", "--conventions", "raw",
                 "--spectrum", "gram", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["conventions"]["name"] == "custom"
    assert out["conventions"]["length_unit"] == "mm" and out["spectrum"] == "gram"
    np.save(tmp_path / "b.npy", np.ones((20, 6, 18)))
    assert main(["select", "--blocks", str(tmp_path / "b.npy"), "-k", "15",
                 "--length-unit", "mm"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "used as given" in err
    assert main(["select", str(tmp_path / "ds"), "-k", "15", "--conventions", "raw,paper"]) == 2
    assert "one --conventions preset" in capsys.readouterr().err


