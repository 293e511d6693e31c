import numpy as np
import pytest

from sim.kinematics import pose_and_jacobian, sample_joint_angles
from sim.parameters import DEG, Parameters, expected_deviations, get_model
from study.identification.jacobian import identification_jacobian, numerical_identification_jacobian


@pytest.fixture
def poses():
    return sample_joint_angles(30, np.random.default_rng(11))


@pytest.mark.parametrize("model", ["paper18", "full"])
def test_blocks_shape_and_numerical_agreement_off_nominal(poses, model):
    params = Parameters.nominal().perturbed(np.random.default_rng(12), scale=4.0)
    ij = identification_jacobian(poses, params, model)
    p = get_model(model).n_parameters
    assert ij.blocks.shape == (30, 6, p)
    assert ij.stacked.shape == (180, p)
    num = numerical_identification_jacobian(poses, params, model, step=1e-5)
    err = np.linalg.norm(ij.blocks - num, axis=(0, 1)) / np.linalg.norm(ij.blocks, axis=(0, 1))
    assert err.max() < 1e-6


def test_row_weighting_noise_divides_by_sigma(poses):
    raw = identification_jacobian(poses).blocks
    w = identification_jacobian(poses, row_weighting="noise", noise_std=(0.5, 0.2))
    np.testing.assert_allclose(w.blocks[:, :3], raw[:, :3] / 0.5)
    np.testing.assert_allclose(w.blocks[:, 3:], raw[:, 3:] / (0.2 * DEG))
    assert "row weighting=noise" in w.describe()


def test_column_scalings(poses):
    raw = identification_jacobian(poses).blocks
    unit = identification_jacobian(poses, column_scaling="unit")
    np.testing.assert_allclose(np.linalg.norm(unit.stacked, axis=0), 1.0)
    np.testing.assert_allclose(unit.blocks, raw * unit.column_scale)
    exp = identification_jacobian(poses, column_scaling="expected")
    np.testing.assert_allclose(exp.blocks, raw * expected_deviations("paper18"))


def test_unknown_options_are_named(poses):
    with pytest.raises(ValueError, match="unknown row weighting 'sigma'"):
        identification_jacobian(poses, row_weighting="sigma")
    with pytest.raises(ValueError, match="unknown column scaling 'max'"):
        identification_jacobian(poses, column_scaling="max")


def test_model_columns_are_chain_columns(poses):
    _, chain = pose_and_jacobian(poses)
    full = identification_jacobian(poses, model="full").blocks
    np.testing.assert_array_equal(full, chain[:, :, get_model("full").indices])
