import numpy as np
import pytest

from sim.parameters import (
    CHAIN,
    CHAIN_NAMES,
    MODELS,
    N_CHAIN,
    CalibrationModel,
    Parameters,
    bounds,
    get_model,
)


def test_chain_names_unique_and_units():
    assert len(set(CHAIN_NAMES)) == N_CHAIN == 27
    for spec in CHAIN:
        assert spec.unit == ("mm" if spec.kind == "length" else "deg")
        assert spec.half_range > 0 and spec.expected_deviation > 0


def test_vector_round_trip_chain_and_models():
    rng = np.random.default_rng(1)
    p = Parameters.nominal().perturbed(rng)
    assert Parameters.from_vector(p.to_vector()) == p
    for name in MODELS:
        sub = p.to_vector(name)
        assert sub.shape == (get_model(name).n_parameters,)
        back = Parameters.from_vector(sub, name, base=p)
        assert back == p
        # parameters outside the model take nominal values when no base is given
        only = Parameters.from_vector(sub, name)
        outside = np.setdiff1d(np.arange(N_CHAIN), get_model(name).indices)
        np.testing.assert_array_equal(only.vector[outside], Parameters.nominal().vector[outside])


def test_wrong_length_errors_name_both_lengths():
    with pytest.raises(ValueError, match=r"paper18.*18 parameters.*length 17"):
        Parameters.from_vector(np.zeros(17), "paper18")
    with pytest.raises(ValueError, match="length 27, got 5"):
        Parameters(np.zeros(5))


def test_non_finite_and_unknown_names_rejected():
    vec = Parameters.nominal().to_vector()
    vec[3] = np.nan
    with pytest.raises(ValueError, match="base_rx"):
        Parameters(vec)
    with pytest.raises(ValueError, match="unknown parameter name"):
        Parameters.from_dict({"a9": 1.0})
    with pytest.raises(ValueError, match="unknown model 'paper19'"):
        get_model("paper19")
    with pytest.raises(ValueError, match="unknown parameter"):
        CalibrationModel("x", ("a1", "zz"), "bad")


def test_display_units_round_trip():
    p = Parameters.nominal().replace(alpha1=-1.5)  # rad
    d = p.to_dict()
    assert d["alpha1"] == pytest.approx(np.degrees(-1.5))
    assert d["a2"] == 400.0
    assert Parameters.from_dict(d) == Parameters.from_vector(p.vector)


def test_bounds_contain_nominal_and_match_models():
    lo, hi = bounds()
    nominal = Parameters.nominal().vector
    assert np.all(lo < nominal) and np.all(nominal < hi)
    lo18, hi18 = bounds("paper18")
    np.testing.assert_array_equal(lo18, lo[get_model("paper18").indices])
    assert hi18.shape == (18,)


def test_perturbed_is_seeded_and_only_touches_named():
    a = Parameters.nominal().perturbed(np.random.default_rng(5), names=["a2", "offset1"])
    b = Parameters.nominal().perturbed(np.random.default_rng(5), names=["a2", "offset1"])
    assert a == b
    changed = [n for n in CHAIN_NAMES if a[n] != Parameters.nominal()[n]]
    assert sorted(changed) == ["a2", "offset1"]


def test_models_are_subsets_and_paper18_drops_four_misalignments():
    full, paper = get_model("full"), get_model("paper18")
    assert paper.n_parameters == 18
    assert set(paper.parameter_names) < set(full.parameter_names)
    assert sorted(set(full.parameter_names) - set(paper.parameter_names)) == sorted(
        ["alpha1", "theta3", "alpha3", "alpha4"])
