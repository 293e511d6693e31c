import json

import numpy as np
import pytest
from scipy import stats

from sim.dataset import encoder_angles, measured_poses, write_dataset
from sim.parameters import Parameters, get_model
from sim.simulate import simulate
from study.calibration import calibrate, residual_functions
from study.calibration.accuracy import truth_from_record
from study.cli import main


def data_arrays(data, frame="poses"):
    table = getattr(data, frame)
    return encoder_angles(table), measured_poses(table)


@pytest.mark.parametrize("model", ["paper18", "full"])
def test_clean_noise_free_recovers_truth_exactly(model):
    data = simulate("clean", 25, 0, seed=4, noise_scale=0.0)
    result = calibrate(*data_arrays(data), model=model)
    truth = truth_from_record(data.truth).params
    m = get_model(model)
    error = (result.x - truth.to_vector(m)) * np.array([s.display_factor for s in m.specs])
    assert result.converged
    assert np.abs(error).max() < 1e-6            # mm or deg
    assert result.final.translation_mm < 1e-6
    assert result.final.rotation_deg < 1e-6
    assert result.initial.translation_mm > 5     # it had something to correct


def test_reported_standard_deviations_are_honest():
    """z = (identified - true) / std should be N(0, 1) for every parameter.

    40 independent seeds per parameter; each parameter's mean z is tested against N(0, 1/40)
    and its sum of z^2 against chi2(40), two-sided, at a total level of 0.001 (Bonferroni
    over 18 parameters and two tests).
    """
    seeds = range(40)
    z = []
    for seed in seeds:
        data = simulate("clean", 30, 0, seed=100 + seed)
        result = calibrate(*data_arrays(data))
        truth = truth_from_record(data.truth).params
        z.append((result.x - truth.to_vector("paper18")) / result.std)
    z = np.array(z)                                    # (seeds, parameters)
    n, p = z.shape
    alpha = 1e-3 / (2 * p)
    mean_limit = stats.norm.ppf(1 - alpha / 2) / np.sqrt(n)
    assert np.all(np.abs(z.mean(axis=0)) < mean_limit), z.mean(axis=0)
    lo, hi = stats.chi2.ppf([alpha / 2, 1 - alpha / 2], n)
    ss = (z**2).sum(axis=0)
    assert np.all((ss > lo) & (ss < hi)), ss / n


@pytest.mark.parametrize("model", ["paper18", "full"])
def test_analytic_jacobian_of_the_residual_matches_differences(model):
    data = simulate("paper", 15, 0, seed=2)
    q, T = data_arrays(data)
    m = get_model(model)
    sigma = np.array([0.2] * 3 + [0.005] * 3)
    # far from the measurements (large residuals), where the SO(3) factor matters
    start = Parameters.nominal().perturbed(np.random.default_rng(0), scale=3.0)
    fun, jac, x0 = residual_functions(q, T, m, start, sigma)
    h = 1e-6
    numeric = np.column_stack([(fun(x0 + h * e) - fun(x0 - h * e)) / (2 * h)
                               for e in np.eye(m.n_parameters)])
    analytic = jac(x0)
    rel = np.linalg.norm(analytic - numeric, axis=0) / np.linalg.norm(numeric, axis=0)
    assert rel.max() < 1e-6
    # and it would fail without the inverse left Jacobian of SO(3)
    assert np.abs(fun(x0).reshape(-1, 6)[:, 3:]).max() > 0.01


def test_bad_inputs_are_named():
    data = simulate("clean", 10, 0, seed=1)
    q, T = data_arrays(data)
    with pytest.raises(ValueError, match="too few poses"):
        calibrate(q[:2], T[:2])
    bad = T.copy()
    bad[3, 0, 3] = np.nan
    with pytest.raises(ValueError, match=r"NaN or inf at pose\(s\) \[3\]"):
        calibrate(q, bad)
    with pytest.raises(ValueError, match="unknown model"):
        calibrate(q, T, model="paper20")
    same = np.repeat(q[:1], 10, axis=0)
    with pytest.raises(ValueError, match="rank-deficient design"):
        calibrate(same, np.repeat(T[:1], 10, axis=0))
    with pytest.raises(ValueError, match="unknown weights"):
        calibrate(q, T, weights="robust")


def test_non_convergence_is_reported():
    data = simulate("paper", 20, 0, seed=1)
    result = calibrate(*data_arrays(data), max_nfev=1)
    assert not result.converged
    assert result.reason.name == "MAX_EVALUATIONS"


@pytest.fixture(scope="module")
def paper_dir(tmp_path_factory):
    path = tmp_path_factory.mktemp("paper")
    write_dataset(simulate("paper", 20, 110, seed=7), path)
    return path


def test_cli_calibrate_json_and_table(paper_dir, capsys):
    assert main(["calibrate", str(paper_dir), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["converged"] is True
    for key in ("initial", "final", "verification"):
        assert set(out["rms"][key]) == {"translation_mm", "rotation_deg"}
    assert out["rms"]["final"]["translation_mm"] < out["rms"]["initial"]["translation_mm"]
    assert len(out["parameters"]) == 18
    assert set(out["parameters"][0]) >= {"name", "unit", "nominal", "identified", "std", "true"}
    assert set(out["true_accuracy"]) == {"translation_mm", "rotation_deg"}
    assert out["seconds"] > 0
    assert main(["calibrate", str(paper_dir), "--poses", "0-14"]) == 0
    text = capsys.readouterr().out
    for word in ("initial", "final", "verification", "RMS translation (mm)",
                 "RMS rotation (deg)", "true accuracy"):
        assert word in text


def test_cli_calibrate_real_data_without_truth_or_verification(paper_dir, tmp_path, capsys):
    (tmp_path / "poses.csv").write_bytes((paper_dir / "poses.csv").read_bytes())
    assert main(["calibrate", str(tmp_path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert "true_accuracy" not in out and "verification" not in out["rms"]
    assert "true" not in out["parameters"][0]
    assert main(["calibrate", str(tmp_path)]) == 0
    assert "no verification poses in the data set" in capsys.readouterr().out
    assert main(["calibrate", str(tmp_path), "--poses", "0,1"]) == 2
    assert "too few poses" in capsys.readouterr().err
    assert main(["calibrate", str(tmp_path), "--poses", "0-5,99"]) == 2
    assert "not in" in capsys.readouterr().err
