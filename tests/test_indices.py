import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import ortho_group

from study.identification.indices import (
    CRITERIA,
    all_criteria,
    criteria_from_eigenvalues,
    criterion_value,
    information_matrices,
    upper_bounds_from_rayleigh,
)


def expected(s):
    s = np.asarray(s, dtype=float)
    m = s.size
    return {"O1": np.prod(s) ** (1 / m) / np.sqrt(m), "O2": s.min() / s.max(), "O3": s.min(),
            "O4": s.min() ** 2 / s.max(), "O5": 1 / np.sum(1 / s)}


def test_diagonal_jacobian_closed_form():
    s = np.array([4.0, 2.0, 1.0, 0.5])
    blocks = np.diag(s)[None]                       # one pose, 4 rows, 4 parameters
    values, rank = all_criteria(blocks)
    assert rank == 4
    for c, v in expected(s).items():
        assert values[c] == pytest.approx(v, rel=1e-12), c
    # O1 by hand: (4*2*1*0.5)^(1/4)/2 = 4^(1/4)/2
    assert values["O1"] == pytest.approx(4 ** 0.25 / 2)
    assert values["O5"] == pytest.approx(1 / (0.25 + 0.5 + 1 + 2))
    gram, _ = all_criteria(blocks, spectrum="gram")
    for c, v in expected(s**2).items():
        assert gram[c] == pytest.approx(v, rel=1e-12), c


def test_orthogonal_blocks_closed_form():
    # two poses whose rows are orthogonal transforms of diag(3, 1) and diag(4, 1) acting on
    # disjoint parameters: stacked singular values are (3, 1, 4, 1)
    q1, q2 = ortho_group.rvs(2, random_state=1), ortho_group.rvs(2, random_state=2)
    b1 = np.zeros((2, 4))
    b1[:, :2] = q1 @ np.diag([3.0, 1.0])
    b2 = np.zeros((2, 4))
    b2[:, 2:] = q2 @ np.diag([4.0, 1.0])
    values, rank = all_criteria(np.stack([b1, b2]))
    assert rank == 4
    for c, v in expected([4.0, 3.0, 1.0, 1.0]).items():
        assert values[c] == pytest.approx(v, rel=1e-10), c


def test_invariance_under_row_permutation_and_orthogonal_rows():
    rng = np.random.default_rng(0)
    blocks = rng.normal(size=(10, 6, 8))
    base, _ = all_criteria(blocks)
    permuted = blocks[:, rng.permutation(6), :]
    rotated = np.stack([ortho_group.rvs(6, random_state=i) @ b for i, b in enumerate(blocks)])
    for other in (permuted, rotated, blocks[rng.permutation(10)]):
        values, _ = all_criteria(other)
        for c in CRITERIA:
            assert values[c] == pytest.approx(base[c], rel=1e-10)


def test_against_numpy_svd():
    rng = np.random.default_rng(3)
    blocks = rng.normal(size=(7, 6, 18)) * np.logspace(0, 2, 18)
    s = np.linalg.svd(blocks.reshape(-1, 18), compute_uv=False)
    for c, v in expected(s).items():
        assert criterion_value(blocks, c) == pytest.approx(v, rel=1e-9), c


def test_gram_scales_linearly_with_repeated_poses():
    rng = np.random.default_rng(4)
    blocks = rng.normal(size=(5, 6, 6))
    twice = np.concatenate([blocks, blocks])
    for c in ("O1", "O3", "O5"):
        assert criterion_value(twice, c, "gram") == pytest.approx(
            2 * criterion_value(blocks, c, "gram"))
        assert criterion_value(twice, c) == pytest.approx(np.sqrt(2) * criterion_value(blocks, c))


def test_rank_deficient_subset_reported_not_valued():
    blocks = np.zeros((2, 3, 4))
    blocks[0, :, :3] = np.eye(3)                    # parameter 3 never seen
    values, rank = all_criteria(blocks)
    assert rank == 3
    assert all(np.isnan(v) for v in values.values())


def test_unknown_criterion():
    with pytest.raises(ValueError, match="unknown criterion 'O7'"):
        criterion_value(np.ones((1, 1, 1)), "O7")


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10**6), n=st.integers(3, 9))
def test_o1_o3_o5_never_increase_when_a_pose_is_removed(seed, n):
    rng = np.random.default_rng(seed)
    blocks = rng.normal(size=(n, 3, 5)) * rng.uniform(0.1, 10, size=5)
    info = information_matrices(blocks)
    full, _ = criteria_from_eigenvalues(np.linalg.eigvalsh(info.sum(0)))
    for drop in range(n):
        lam = np.linalg.eigvalsh(np.delete(info, drop, axis=0).sum(0))
        for spectrum in ("singular", "gram"):
            full_s, _ = criteria_from_eigenvalues(np.linalg.eigvalsh(info.sum(0)), spectrum)
            part, _ = criteria_from_eigenvalues(lam, spectrum)
            for c in (0, 2, 4):
                if np.isfinite(part[c]):
                    assert part[c] <= full_s[c] * (1 + 1e-12)
    assert np.all(np.isfinite(full))


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10**6))
def test_rayleigh_bounds_are_upper_bounds(seed):
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(30, 6))
    M = a.T @ a
    _, V = np.linalg.eigh(M)
    b = rng.normal(size=(4, 6))
    M2 = M + b.T @ b
    d = np.einsum("pk,pq,qk->k", V, M2, V)[None]
    exact, _ = criteria_from_eigenvalues(np.linalg.eigvalsh(M2)[None])
    for spectrum in ("singular", "gram"):
        exact, _ = criteria_from_eigenvalues(np.linalg.eigvalsh(M2)[None], spectrum)
        for i, c in enumerate(CRITERIA):
            ub = upper_bounds_from_rayleigh(d, c, spectrum)[0]
            assert ub >= exact[0, i] * (1 - 1e-12), (c, spectrum)
