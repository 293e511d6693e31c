import numpy as np

from sim.kinematics import pose_and_jacobian, sample_joint_angles
from sim.parameters import CHAIN_NAMES, FULL_PARAMETERS, PREFERENCE_ORDER, get_model
from study.identification.identifiability import analyse, numerical_rank, select_identifiable


def test_chain_rank_is_22_and_qr_reproduces_full_model():
    report = analyse("full", n_poses=200, seed=0)
    assert report.full_chain_rank == 22
    assert report.identifiable_set == FULL_PARAMETERS
    assert report.rank == 22 and report.full_column_rank
    assert report.residual_gap > 1e6     # the choice is far from the tolerance
    dropped = {d.name for d in report.dropped}
    assert dropped == {"base_rz", "tool_z", "tool_rz", "d1", "a3"}


def test_paper18_has_full_column_rank_18():
    report = analyse("paper18", n_poses=200, seed=1)
    assert report.model.n_parameters == 18
    assert report.rank == 18


def test_selection_is_independent_of_pose_sample():
    a = analyse("full", n_poses=150, seed=5).identifiable_set
    b = analyse("full", n_poses=300, seed=9).identifiable_set
    assert a == b == FULL_PARAMETERS


def test_dependencies_are_explained():
    report = analyse("full")
    combos = {d.name: d.combination for d in report.dropped}
    assert combos["base_rz"] == {"offset1": 1.0} or abs(combos["base_rz"]["offset1"] - 1) < 1e-9
    # a tool rotation about the J5 axis is the J5 offset plus a tool shift of tool_x (50 mm)
    assert abs(combos["tool_rz"]["offset5"] - 1.0) < 1e-9
    assert abs(combos["tool_rz"]["tool_y"] + 50.0) < 1e-6


def test_preference_order_changes_what_is_kept():
    q = sample_joint_angles(100, np.random.default_rng(0))
    _, jac = pose_and_jacobian(q)
    stacked = jac.reshape(-1, 27)
    order = ("base_rz", *tuple(n for n in PREFERENCE_ORDER if n != "base_rz"))
    kept, _dropped, _ = select_identifiable(stacked, CHAIN_NAMES, order)
    assert "base_rz" in kept and "offset1" not in kept
    assert len(kept) == 22


def test_rank_of_dependent_columns():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(50, 4))
    a = np.column_stack([a, a[:, 0] * 1e3 + a[:, 1]])   # dependent, different scale
    rank, sv = numerical_rank(a)
    assert rank == 4 and sv.shape == (5,)


def test_full_model_is_the_documented_set():
    assert get_model("full").parameter_names == FULL_PARAMETERS
