"""Exact selection (branch and bound), multi-start searches and ``--criterion all``."""

import json

import numpy as np
import pytest

from sim.kinematics import sample_joint_angles
from study.cli import main
from study.identification.jacobian import identification_jacobian
from study.selection import Problem, exhaustive, exhaustive_all, multi_start, run_search
from study.selection.exact import exact


def _blocks(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    if seed % 2:                 # random blocks with column scales spread over 2.6 decades
        return rng.normal(size=(13, 6, 10)) * np.exp(rng.uniform(-3, 3, 10))
    return identification_jacobian(sample_joint_angles(13, rng)).blocks


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("criterion", ["O1", "O3", "O5"])
@pytest.mark.parametrize("spectrum", ["singular", "gram"])
def test_exact_equals_exhaustive(seed, criterion, spectrum):
    problem = Problem(_blocks(seed), criterion, spectrum)
    k = 6 + seed % 4
    truth = exhaustive(problem, k)
    found = exact(problem, k, leaf_subsets=0 if seed < 3 else 2048)   # pure B&B, then mixed
    assert found.info["exact"] and found.info["gap"] == 0.0
    assert found.value >= truth.value * (1 - 1e-9)
    assert found.value <= truth.value * (1 + 1e-12)       # nothing beats the optimum
    assert found.bound == pytest.approx(found.value)


def test_exact_paper_pool_15_of_20_matches_all_five_exhaustive():
    rng = np.random.default_rng(3)
    problem = Problem(identification_jacobian(sample_joint_angles(20, rng)).blocks, "O1")
    optimum = exhaustive_all(problem, 15)
    for c in ("O1", "O3", "O5"):
        found = exact(problem.with_criterion(c), 15)
        assert np.array_equal(found.selected, optimum[c].selected)


def test_limits_stop_with_a_valid_certified_gap():
    problem = Problem(_blocks(1), "O1")
    truth = exhaustive(problem, 7)
    stopped = exact(problem, 7, node_limit=1, leaf_subsets=0)
    assert not stopped.info["exact"] and stopped.info["stopped_by"] == "node limit"
    assert stopped.info["nodes"] == 1
    assert stopped.bound >= truth.value * (1 - 1e-12)      # the gap is a real bound
    assert stopped.value <= truth.value * (1 + 1e-12)
    assert stopped.info["gap"] == pytest.approx(stopped.bound / stopped.value - 1)
    timed = exact(problem, 7, time_limit=1e-9, leaf_subsets=0)
    assert timed.info["stopped_by"] == "time limit"


def test_exact_says_when_no_subset_has_full_rank():
    from sim.errors import RankDeficientError

    problem = Problem(_blocks(0), "O1")            # 13 poses of the 18-parameter platform
    if np.isfinite(exhaustive(problem, 4).value):
        pytest.skip("this pool has a full-rank 4-subset")
    with pytest.raises(RankDeficientError, match="no 4-subset"):
        exact(problem, 4)


def test_exact_refuses_ratio_criteria_and_bad_tolerance():
    problem = Problem(_blocks(0), "O2")
    with pytest.raises(ValueError, match="concave criterion"):
        exact(problem, 6)
    with pytest.raises(ValueError, match="rtol"):
        exact(problem.with_criterion("O1"), 6, rtol=0)


def test_multi_start_keeps_the_best_and_is_seeded():
    problem = Problem(_blocks(1), "O1")
    plain = run_search(problem, 6, "exchange")
    best = multi_start(problem, 6, "exchange", 6, np.random.default_rng(4))
    again = multi_start(problem, 6, "exchange", 6, np.random.default_rng(4))
    assert best.value >= plain.value and best.info["starts"] == 6
    assert best.value == max(best.info["start_values"])
    assert np.array_equal(best.selected, again.selected)
    assert best.info["start_values"][0] == pytest.approx(plain.value)
    greedy5 = run_search(problem, 6, "greedy", rng=np.random.default_rng(0), starts=5)
    assert greedy5.value >= run_search(problem, 6, "greedy").value
    with pytest.raises(ValueError, match="Generator"):
        multi_start(problem, 6, "greedy", 3, None)
    with pytest.raises(ValueError, match="starts"):
        run_search(problem, 6, "elimination", starts=3)


def test_exchange_from_the_relaxation():
    problem = Problem(_blocks(2), "O1")
    result = run_search(problem, 6, "exchange", start="relaxation")
    assert result.value >= problem.value_of(result.info["start"])[0] - 1e-12


def test_cli_exact_and_criterion_all(tmp_path, capsys):
    blocks = tmp_path / "b.npy"
    np.save(blocks, _blocks(0))
    assert main(["select", "--blocks", str(blocks), "-k", "6", "--search", "exact",
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["exact"] is True and out["gap"] == 0 and out["nodes"] >= 1
    assert out["seconds"] > 0 and "certificate" in out["info"]
    assert main(["select", "--blocks", str(blocks), "-k", "6", "--search", "exhaustive",
                 "--criterion", "all", "--json"]) == 0
    every = json.loads(capsys.readouterr().out)["results"]
    assert sorted(every) == ["O1", "O2", "O3", "O4", "O5"]
    assert main(["select", "--blocks", str(blocks), "-k", "6", "--search", "exact",
                 "--criterion", "all", "--json"]) == 0
    exact_all = json.loads(capsys.readouterr().out)["results"]
    for c in ("O1", "O3", "O5"):
        assert exact_all[c]["selected"] == every[c]["selected"]
    assert "skipped" in exact_all["O2"]
    assert main(["select", "--blocks", str(blocks), "-k", "6", "--search", "elimination",
                 "--starts", "3"]) == 2
    assert "--starts applies to greedy and exchange" in capsys.readouterr().err
    assert main(["select", "--blocks", str(blocks), "-k", "6", "--search", "greedy",
                 "--criterion", "all"]) == 2


@pytest.mark.parametrize("extra, message", [
    (["--search", "exact", "--time-limit", "0"], "--time-limit must be > 0"),
    (["--search", "exact", "--node-limit", "0"], "--node-limit must be >= 1"),
    (["--search", "exchange", "--starts", "0"], "--starts must be between 1 and 10,000"),
    (["--search", "exact", "--criterion", "O2"], "concave criterion"),
    (["--search", "exact", "-k", "40"], "larger than the pool"),
])
def test_cli_exact_options_refuse_bad_values_in_one_line(tmp_path, capsys, extra, message):
    blocks = tmp_path / "b.npy"
    np.save(blocks, _blocks(0))
    argv = ["select", "--blocks", str(blocks), "-k", "6", *extra]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err


def test_a_search_stopped_at_once_still_reports_the_root_bound():
    """--time-limit shorter than the start returned no bound ("bound": Infinity)."""
    rng = np.random.default_rng(4)
    problem = Problem(rng.standard_normal((40, 6, 8)), "O1")
    found = exact(problem, 12, time_limit=1e-9)
    assert found.info["stopped_by"] == "time limit" and found.info["nodes"] == 1
    assert np.isfinite(found.bound) and found.bound >= found.value
    assert found.gap == pytest.approx(found.info["gap"], rel=1e-12)   # one definition
    assert found.gap == pytest.approx(found.bound / found.value - 1, rel=1e-9)


def test_the_barrier_newton_solves_o5_gram_with_its_exact_derivatives():
    """-tr(M^-1): gradient as phi_and_gradient's, -Hessian = Z Z^T by finite differences."""
    from study.selection.concave import certificate, phi_and_gradient
    from study.selection.newton import _surrogate, barrier_newton

    rng = np.random.default_rng(5)
    blocks = rng.normal(size=(14, 6, 9)) * np.exp(rng.uniform(-2, 2, 9))
    info = np.einsum("nrp,nrq->npq", blocks, blocks)
    w = rng.uniform(0.2, 0.8, 14)
    M = np.tensordot(w, info, axes=1)
    phi, g, Z = _surrogate("inverse_trace", M, blocks, hessian=True)
    ref_phi, ref_g = phi_and_gradient("O5", "gram", np.zeros((9, 9)), info, w)
    assert phi == pytest.approx(ref_phi, rel=1e-12) and np.allclose(g, ref_g, rtol=1e-10)
    h = 1e-6
    for j in range(3):
        up = _surrogate("inverse_trace", M + h * info[j], blocks, hessian=False)[1]
        down = _surrogate("inverse_trace", M - h * info[j], blocks, hessian=False)[1]
        assert np.allclose((up - down) / (2 * h), -(Z @ Z.T)[:, j], rtol=1e-5)
    phi, g, w, steps = barrier_newton("inverse_trace", np.zeros((9, 9)), info, blocks,
                                      np.full(14, 5 / 14), 5)
    assert steps > 0 and abs(w.sum() - 5) < 1e-9 and np.all((w > 0) & (w < 1))
    assert certificate(phi, g, w, 5) - phi <= 1e-9 * abs(phi)     # solved to the end
    with pytest.raises(ValueError, match="unknown surrogate"):
        barrier_newton("trace", np.zeros((9, 9)), info, blocks, w, 5)


@pytest.mark.parametrize("seed", range(4))
def test_an_o5_gram_node_bound_by_newton_holds_and_is_tighter_than_the_root_ascent(seed):
    from study.selection.exact import BranchAndBound
    from study.selection.relaxation import relaxation_bound

    problem = Problem(_blocks(seed), "O5", "gram")
    n, k = problem.n_poses, 7
    best = exhaustive(problem, k).value
    node = BranchAndBound(problem, k, 1e-9).relax(np.zeros(n, bool), np.ones(n, bool), k, None)
    ascent, _, info = relaxation_bound(problem, k)
    assert info["certificate"].startswith("projected gradient")
    assert node.steps > 0 and best <= node.bound * (1 + 1e-12)
    assert node.bound <= ascent * (1 + 1e-9)          # solved to 1e-7, the ascent to 1e-4
