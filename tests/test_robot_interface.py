"""The simulation's robot interface: the platform and a URDF arm as two adapters of one seam.

Both adapters of :class:`sim.robots.SimulatedRobot` draw a true robot and measure it the same
way for every caller (worlds, z-scores, envs), keep their own draw order (the sets a seed
gave before the seam existed), count what they leave out, and resolve by name in the library.
"""

import numpy as np
import pytest

from sim.robots import PlatformArm, simulated_robot
from sim.scenarios import get_scenario


@pytest.fixture()
def arm(arm_files):
    return simulated_robot(str(arm_files / "arm.urdf"), "base", "tcp")


def test_names_resolve_in_the_library(arm_files):
    from sim.serial.measure import TrackedArm

    assert isinstance(simulated_robot(), PlatformArm)
    assert isinstance(simulated_robot("platform"), PlatformArm)
    robot = simulated_robot(str(arm_files / "arm.urdf"), "base", "tcp", measure="position")
    assert isinstance(robot, TrackedArm) and robot.measure_kind == "position"
    assert robot.mm_per_length == 1000.0 and PlatformArm().mm_per_length == 1.0
    with pytest.raises(ValueError, match="base= and tool="):
        simulated_robot(str(arm_files / "arm.urdf"))
    with pytest.raises(ValueError, match="measure='position' is for serial robots"):
        simulated_robot(None, measure="position")
    with pytest.raises(ValueError, match="unknown measurement 'orientation'; the tracker "
                                         "measures the tool's pose or position"):
        simulated_robot(str(arm_files / "arm.urdf"), "base", "tcp", measure="orientation")


def test_an_example_name_wins_over_a_folder_of_that_name(tmp_path, monkeypatch):
    pytest.importorskip("cmeel", reason="example-robot-data (the robots extra) is missing")
    (tmp_path / "ur10").mkdir()
    monkeypatch.chdir(tmp_path)
    robot = simulated_robot("ur10")
    assert robot.name.startswith("ur10") and robot.limits.shape == (6, 2)


@pytest.mark.parametrize("which", ["platform", "arm"])
def test_a_draw_is_the_same_bytes_from_the_same_seed(which, arm):
    robot = PlatformArm() if which == "platform" else arm
    first = robot.draw("clean", [6, 3, 0], 5)
    again = robot.draw("clean", [6, 3, 0], 5)
    other = robot.draw("clean", [6, 3, 0], 6)
    joints = robot.limits.shape[0]
    for a, b, size in zip(first.sets, again.sets, (6, 3, 0), strict=True):
        assert a.readings.shape == (size, joints) and a.measured.shape == (size, 4, 4)
        assert a.readings.tobytes() == b.readings.tobytes()
        assert a.measured.tobytes() == b.measured.tobytes()
    assert not np.array_equal(first.sets[0].readings, other.sets[0].readings)
    # the stream goes on after the draw, the same for the same seed
    assert first.rng.random() == again.rng.random()


def test_the_platform_draws_what_simulate_writes():
    from sim.dataset import encoder_angles, measured_poses
    from sim.simulate import simulate

    data = simulate("paper", 8, 4, seed=3)
    drawn = PlatformArm().draw("paper", [8, 4], 3)
    assert drawn.record == data.truth and drawn.truth == data.truth.robot()
    assert np.array_equal(drawn.sets[0].readings, encoder_angles(data.poses))
    assert np.array_equal(drawn.sets[1].measured, measured_poses(data.verification))
    assert drawn.sets[1].rejected == data.truth.rejected["verification"]


def test_a_serial_draw_is_what_simulate_serial_writes(arm, arm_files):
    from sim.serial.simulate import run_settings, simulate_serial

    settings = run_settings(str(arm_files / "arm.urdf"), "base", "tcp", None, "pose",
                            "clean", 4, 1.0)
    data = simulate_serial(arm, settings, get_scenario("clean"), 10, 5,
                           np.random.default_rng(4))
    drawn = arm.draw("clean", [10, 5], 4)
    assert np.array_equal(drawn.truth, data.truth.errors)
    q, measured = data.arrays()
    assert np.allclose(drawn.sets[0].readings, q, rtol=0, atol=1e-9)       # the table's %.10g
    assert np.allclose(drawn.sets[0].measured, measured, rtol=0, atol=1e-9)


@pytest.mark.parametrize("which", ["platform", "arm"])
def test_a_measurement_keeps_what_was_seen_and_counts_the_rest(which, arm):
    robot = PlatformArm() if which == "platform" else arm
    scenario = get_scenario("paper" if which == "platform" else "clean")
    rng = np.random.default_rng(0)
    truth = robot.sample_truth(scenario, rng)
    q = robot.spread(60, rng)
    got = robot.measure(truth, q, scenario, rng)
    kept = got.readings.shape[0]
    assert 0 < kept <= 60 and got.measured.shape == (kept, 4, 4)
    assert kept + sum(got.rejected.values()) == 60, got.rejected
    assert all(isinstance(n, int) and n > 0 for n in got.rejected.values())
    inside = (got.q >= robot.limits[:, 0] - 1e-9) & (got.q <= robot.limits[:, 1] + 1e-9)
    assert inside.all()


def test_collected_arm_poses_count_self_collisions(arm_files):
    from sim.serial.collision import SelfCollision

    class EveryOther(SelfCollision):
        def __init__(self):
            pass

        def colliding(self, q):
            return np.arange(q.shape[0]) % 2 == 0

    import dataclasses

    robot = dataclasses.replace(simulated_robot(str(arm_files / "arm.urdf"), "base", "tcp"),
                                collision=EveryOther())
    rng = np.random.default_rng(2)
    got = robot.collect(robot.sample_truth(None, rng), 20, get_scenario("clean"), rng)
    assert got.readings.shape[0] == 20
    assert got.rejected.get("self-collision", 0) >= 20


def test_one_mechanism_per_true_robot_on_the_platform():
    robot, scenario = PlatformArm(), get_scenario("clean")
    rng = np.random.default_rng(1)
    first, second = robot.sample_truth(scenario, rng), robot.sample_truth(scenario, rng)
    compiled = robot.mechanism(first, scenario)
    assert robot.mechanism(first, scenario) is compiled
    assert robot.mechanism(second, scenario).truth is second
    import dataclasses

    stiffer = dataclasses.replace(scenario, model_options=dataclasses.replace(
        scenario.model_options, servo_kp=2 * scenario.model_options.servo_kp))
    assert robot.mechanism(second, stiffer) is not robot.mechanism(second, scenario)


@pytest.mark.parametrize(("options", "named"), [
    (["--measure", "position"], "--measure position is"),
    (["--base", "b", "--tool-offset", "0", "0", "0.1"], "--base, --tool-offset are")])
def test_a_serial_option_without_a_serial_robot_is_refused_not_ignored(tmp_path, capsys,
                                                                        options, named):
    from study.cli import main

    out = tmp_path / "set"
    assert main(["simulate", "--poses", "5", "--verification", "0", *options,
                 "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert named + " for a serial robot (--robot" in err and err.count("\n") == 1
    assert not out.exists()


def test_too_few_kept_poses_is_one_error_with_the_counts_and_reasons():
    from sim.measured import collect_rounds
    from sim.serial.measure import SerialMeasurements

    def nothing_seen(n):
        return SerialMeasurements(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros((0, 4, 4)),
                                  np.zeros(0), rejected={"not visible to the tracker": n})

    with pytest.raises(RuntimeError, match=r"only 0 of 96 poses commanded in 3 rounds were "
                                           r"kept \(needed 5\); rejected: \{'not visible"):
        collect_rounds(nothing_seen, 5, lambda kept: 32, max_rounds=3)


def test_the_platform_collects_kept_poses_from_one_stream():
    robot, scenario = PlatformArm(), get_scenario("paper")
    rng = np.random.default_rng(4)
    truth = robot.sample_truth(scenario, rng)
    state = rng.bit_generator.state
    got = robot.collect(truth, 12, scenario, rng)
    assert got.readings.shape == (12, 4) and got.measured.shape == (12, 4, 4)
    assert np.all(got.fit_error_mm <= scenario.tracker.cutoff_mm)
    same = np.random.default_rng()
    same.bit_generator.state = state
    again = PlatformArm().collect(truth, 12, scenario, same)      # a new mechanism, same draws
    assert again.readings.tobytes() == got.readings.tobytes()
    other = robot.collect(truth, 12, scenario, np.random.default_rng(5))
    assert not np.array_equal(got.readings, other.readings)


def test_the_interface_is_exported_from_sim():
    import sim

    assert sim.simulated_robot is simulated_robot and sim.PlatformArm is PlatformArm
    assert {"SimulatedRobot", "TrackedArm", "simulated_robot"} <= set(sim.__all__)
