"""The fast paths equal the plain ones: batched pools, compiled env kernels, the LM wrapper.

Each fast path (issue 15's speed work) is checked against the code it replaces, run on the
same inputs: bit for bit where the operations are the same, to rounding where they differ.
"""

import itertools

import gymnasium as gym
import numpy as np
import pytest
from scipy.optimize import least_squares

import study.env  # noqa: F401 (registers the environments)
from sim.chain import _GEMM_POSES, compiled
from sim.kinematics import CHAIN_OPS, FIXED, N_CHAIN, _with_j3, build_chain, tilted_fixed_matrices
from sim.parameters import DEG, Parameters, expected_deviations, get_model
from sim.scenarios import get_scenario
from sim.simulate import measure_rigid, measure_rigid_many, spread_joint_angles
from sim.truth import true_marker_positions, true_marker_positions_many
from study.calibration import accuracy_only, calibrate
from study.calibration.lm import lm_solve
from study.calibration.residuals import residual_functions
from study.env.base import CompiledInformationState, InformationState
from study.env.features import CandidateFeatures
from study.env.kernels import candidate_gains
from study.env.platform_pools import MAX_POOL_DRAWS, PoolStream, draw_platform_pools
from study.identification.conventions import get_conventions


def _robots(scenario, count, seed, poses=20):
    rng = np.random.default_rng(seed)
    truths = [scenario.sample_truth(rng) for _ in range(count)]
    theta = np.stack([spread_joint_angles(poses, rng) for _ in range(count)])
    return truths, theta


@pytest.mark.parametrize("name", ["clean", "paper"])
def test_many_robots_at_once_equal_each_robot_alone(name):
    scenario = get_scenario(name)
    truths, theta = _robots(scenario, 5, 3)
    markers, poses = true_marker_positions_many(theta, truths)
    for b, truth in enumerate(truths):
        alone = true_marker_positions(theta[b], truth)
        assert np.array_equal(markers[b], alone[0]) and np.array_equal(poses[b], alone[1])
    # one robot batched draws exactly what the unbatched measurement draws
    one = measure_rigid(theta[0], truths[0], scenario, np.random.default_rng(9))
    many = measure_rigid_many(theta[:1], truths[:1], scenario, np.random.default_rng(9))
    assert np.array_equal(one[0], many[0][0])
    assert np.array_equal(one[1].poses, many[1].poses, equal_nan=True)
    assert np.array_equal(one[2], many[2][0])


def test_tilted_fixed_matrices_are_those_of_the_tilted_chain():
    rng = np.random.default_rng(0)
    j1, j4 = rng.normal(size=(6, 2)) * 0.01, rng.normal(size=(6, 2)) * 0.01
    got = tilted_fixed_matrices(j1, j4)
    for b in range(6):
        ops = build_chain(tuple(j1[b]), tuple(j4[b]))
        assert np.array_equal(got[b], np.stack([op.matrix for op in ops if op.kind == FIXED]))
    wrong = tilted_fixed_matrices(j1[:, ::-1], j4)          # the test can fail
    assert not np.array_equal(wrong, got)


def test_jacobian_is_the_same_on_both_sides_of_the_matrix_product_switch():
    chain = compiled(CHAIN_OPS, N_CHAIN)
    p = Parameters.nominal().vector + 1e-3
    q = _with_j3(np.random.default_rng(1).uniform(-0.6, 0.6, (_GEMM_POSES, 4)))
    many_end, many_jac = chain.evaluate(q, p, jacobian=True)        # one product per run
    for i in range(0, _GEMM_POSES, 8):                             # broadcast products
        end, jac = chain.evaluate(q[i:i + 8], p, jacobian=True)
        np.testing.assert_allclose(jac, many_jac[i:i + 8], rtol=0, atol=1e-12)
        np.testing.assert_allclose(end, many_end[i:i + 8], rtol=0, atol=1e-12)


def test_pool_stream_draws_one_unbatched_pool_after_a_seed_then_blocks():
    scenario, conventions = get_scenario("clean"), get_conventions("paper")
    rng = np.random.default_rng(42)
    stream = PoolStream(scenario, conventions, lambda: spread_joint_angles(20, rng), 6)
    first = stream.next(rng)
    # the same draws by hand: robot, pool, tracker, encoders, blocks
    ref = np.random.default_rng(42)
    truth = scenario.sample_truth(ref)
    theta = spread_joint_angles(20, ref)
    readings, tracked, keep = measure_rigid(theta, truth, scenario, ref)
    assert first.truth == truth and np.array_equal(first.theta, theta)
    assert np.array_equal(first.readings, readings) and np.array_equal(first.visible, keep)
    assert np.array_equal(first.tracked_poses, tracked.poses, equal_nan=True)
    np.testing.assert_allclose(first.blocks, conventions.blocks(readings).blocks, rtol=0,
                               atol=1e-15)
    later = [stream.next(rng) for _ in range(10)]                  # from a block of 8 ...
    assert len(stream._pending) == 8 * 8 - 10 + 8                   # ... then one of 64
    assert len({p.truth for p in [first, *later]}) == 11            # all different robots
    stream.restart()
    assert not stream._pending


def test_pool_stream_gives_up_in_one_line_when_no_pool_is_measurable():
    scenario, conventions = get_scenario("clean"), get_conventions("paper")
    rng = np.random.default_rng(0)
    stream = PoolStream(scenario, conventions, lambda: spread_joint_angles(5, rng), 6)
    with pytest.raises(RuntimeError, match=r"(\d+) pools of 5 candidates had fewer than "
                                           "k=6 measurable poses") as err:
        stream.next(rng)
    assert int(str(err.value).split()[0]) >= MAX_POOL_DRAWS


def test_unit_column_scaling_scales_each_pool_by_its_own_norms():
    scenario, conventions = get_scenario("clean"), get_conventions("paper",
                                                                    column_scaling="unit")
    rng = np.random.default_rng(5)
    pools = draw_platform_pools(3, scenario, conventions, rng,
                                lambda: spread_joint_angles(20, rng))
    for pool in pools:
        np.testing.assert_allclose(pool.blocks, conventions.blocks(pool.readings).blocks,
                                   rtol=0, atol=1e-15)


@pytest.mark.parametrize("preset, rtol", [("paper", 1e-9), ("weighted", 1e-9), ("raw", 1e-5)])
def test_compiled_gains_equal_the_eigendecomposition_reference(preset, rtol):
    blocks = get_conventions(preset).blocks(spread_joint_angles(
        20, np.random.default_rng(0))).blocks
    features = CandidateFeatures(blocks, "O1", "gram")
    for chosen in ([], [1], [1, 4, 7], [1, 4, 7, 9, 11, 13]):
        matrix = features.info[chosen].sum(axis=0) if chosen else np.zeros((18, 18))
        open_ = np.ones(20, dtype=bool)
        open_[chosen] = False
        lam, vectors = features.spectrum_of(matrix)
        logdet, leverage, crit = features.compute(matrix, lam, vectors, np.flatnonzero(open_))
        rows, fast_crit, log_value = features.observe(matrix, open_)
        np.testing.assert_allclose(fast_crit, crit, rtol=rtol, atol=1e-12)
        np.testing.assert_allclose(log_value, features.log_criterion(lam), rtol=rtol)
        np.testing.assert_allclose(rows[0], np.tanh(logdet / 18), rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(rows[1], np.clip(leverage, 0, 1), rtol=1e-6, atol=1e-7)
        assert np.all(rows[:, ~open_] == 0)
    # a matrix that is not positive definite is reported, not used
    out = np.zeros(20)
    assert np.isnan(candidate_gains(-np.eye(18), features.blocks, open_, out, out.copy()))


def test_compiled_spectrum_equals_the_numpy_spectrum():
    blocks = get_conventions("paper").blocks(spread_joint_angles(
        12, np.random.default_rng(2))).blocks
    plain, fast = InformationState("O1", "gram"), CompiledInformationState("O1", "gram")
    for block in blocks:
        info = block.T @ block
        gain = plain.add(info), fast.add(info)
        assert plain.rank == fast.rank
        np.testing.assert_allclose(fast.eigenvalues, plain.eigenvalues, rtol=0,
                                   atol=1e-12 * plain.eigenvalues[-1])
        np.testing.assert_allclose(fast.log_sv, plain.log_sv, rtol=1e-6)
        np.testing.assert_allclose(gain[1], gain[0], rtol=1e-9, atol=1e-300)
    # rank deficient after one pose: the null space reads the floor, not rounding noise
    one = CompiledInformationState("O1", "gram")
    one.add(blocks[0].T @ blocks[0])
    assert one.rank == 6 and np.all(one.log_sv[:12] == -12.0) and np.all(one.log_sv[12:] > -12)


def _calibration_problems():
    scenario = get_scenario("paper")
    sigma = np.array([0.1] * 3 + [0.01 * DEG] * 3)
    for seed in range(6):
        rng = np.random.default_rng(seed)
        truth = scenario.sample_truth(rng)
        readings, tracked, keep = measure_rigid(spread_joint_angles(30, rng), truth,
                                                scenario, rng)
        for n in (6, 15):
            ids = np.flatnonzero(keep)[:n]
            yield readings[ids], tracked.poses[ids], sigma


def test_lm_solve_follows_least_squares_step_for_step():
    model = get_model("paper18")
    for q, measured, sigma in _calibration_problems():
        fun, jac, x0 = residual_functions(q, measured, model, Parameters.nominal(), sigma)
        ref = least_squares(fun, x0, jac=jac, method="lm", x_scale=expected_deviations(model),
                            ftol=1e-15, xtol=1e-15, gtol=1e-15, max_nfev=200)
        fun, jac, x0 = residual_functions(q, measured, model, Parameters.nominal(), sigma)
        got = lm_solve(fun, jac, x0, expected_deviations(model), 1e-15, 200)
        assert np.array_equal(got.x, ref.x) and np.array_equal(got.fun, ref.fun)
        assert np.array_equal(got.jac, ref.jac)
        assert (got.status, got.message, got.nfev, got.njev) == (ref.status, ref.message,
                                                                  ref.nfev, ref.njev)


def test_scoring_tolerance_and_accuracy_only_change_what_they_say():
    # 15 poses (the second problem): six leave too few degrees of freedom for every std
    q, measured, _ = list(itertools.islice(_calibration_problems(), 2))[1]
    full = calibrate(q, measured)
    loose = calibrate(q, measured, tol=1e-12)
    scale = expected_deviations(full.model)
    assert np.max(np.abs(loose.x - full.x) / scale) < 1e-3     # documented: < 2e-4
    assert loose.function_evaluations < full.function_evaluations
    with accuracy_only():
        lean = calibrate(q, measured)
    assert np.array_equal(lean.x, full.x)                 # the estimate is the same
    assert np.all(np.isnan(lean.std)) and np.isnan(lean.final.translation_mm)
    assert np.all(np.isfinite(full.std))
    with pytest.raises(ValueError, match="tol must lie between"):
        calibrate(q, measured, tol=0.0)


def test_v0_and_v1_seeded_episodes_do_not_depend_on_earlier_blocks():
    for env_id in ("posecal/PoseSelection-v0", "posecal/PoseSelection-v1"):
        fresh = gym.make(env_id)
        obs_fresh, _ = fresh.reset(seed=77)
        used = gym.make(env_id)
        used.reset(seed=1)
        for _ in range(3):                                 # drain into a block
            used.reset()
        obs_used, _ = used.reset(seed=77)
        for key in obs_fresh:
            assert np.array_equal(obs_fresh[key], obs_used[key]), (env_id, key)
        assert fresh.unwrapped.truth == used.unwrapped.truth
