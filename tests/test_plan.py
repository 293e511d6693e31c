"""``plan``: the poses to measure on a serial robot, chosen and ordered for short travel."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from study.cli import main
from study.selection.plan import short_tour, tour_length


def test_the_tour_is_a_short_open_path():
    rng = np.random.default_rng(0)
    line = rng.permutation(np.linspace(0.0, 1.0, 12))[:, None] * np.ones((1, 3))
    order = short_tour(line)
    assert sorted(order.tolist()) == list(range(12))
    assert tour_length(line, order) == pytest.approx(np.sqrt(3.0), rel=1e-12)   # end to end
    cloud = rng.uniform(-1, 1, (40, 6))
    order = short_tour(cloud)
    assert sorted(order.tolist()) == list(range(40))
    assert tour_length(cloud, order) < 0.6 * tour_length(cloud, np.arange(40))
    for i in range(39):                        # 2-opt optimal: no reversal shortens it
        for j in range(i + 1, 40):
            trial = order.copy()
            trial[i:j + 1] = trial[i:j + 1][::-1]
            assert tour_length(cloud, trial) >= tour_length(cloud, order) - 1e-9


def test_plan_writes_measurable_poses_in_a_short_order(tmp_path, capsys):
    from sim.scenarios import get_scenario
    from sim.serial.dataset import reading_columns
    from study.identification.serial_model import measured_setup

    out = tmp_path / "plan"
    assert main(["plan", "--robot", "ur10", "--poses", "15", "--pool", "60", "--seed", "2",
                 "--out", str(out)]) == 0
    assert "shorter" in capsys.readouterr().out
    table = pd.read_csv(out / "plan.csv")
    meta = json.loads((out / "plan.json").read_text())
    assert len(table) == 15 and table["order"].tolist() == list(range(1, 16))
    assert table["pool_id"].is_unique
    assert meta["joint_travel"] <= meta["joint_travel_pool_order"]
    assert meta["predicted_rms"]["translation_mm"] > 0 and len(meta["sha256"]) == 64
    arm, model = measured_setup(meta["robot"], meta["base"], meta["tool"], None, "pose")
    q = np.radians(table[reading_columns(arm.seen)].to_numpy())
    lo = np.array([j.lower for j in arm.seen.chain.joints])
    hi = np.array([j.upper for j in arm.seen.chain.joints])
    assert np.all((q >= lo - 1e-9) & (q <= hi + 1e-9))
    assert not arm.colliding(q).any()
    expected = arm.seen.forward(q)[:, :3, 3] * 1000.0
    assert np.allclose(table[["expected_tx_mm", "expected_ty_mm", "expected_tz_mm"]],
                       expected, atol=1e-5)
    # the chosen set is the search's on the same candidates (the tour only reorders it)
    from study.selection import select

    rng = np.random.default_rng(2)
    pool = arm.collect(np.zeros(arm.seen.n_errors), 60, get_scenario("clean"), rng,
                       noise_scale=0)
    found = select(model.blocks(pool.q), 15, "O1", search="exchange", rng=rng)
    assert sorted(table["pool_id"].tolist()) == sorted(found.selected.tolist())
    assert meta["value"] == pytest.approx(found.value, rel=1e-12)


def test_no_planned_pose_touches_the_scene_or_itself(tmp_path, capsys):
    """``plan --scene``: a wall through the workspace; every planned pose is clear of it and
    of the robot itself (MuJoCo's contacts on the true geometry), while random poses are not,
    and a moving link inside the wall at the zero configuration is not excused."""
    from sim.serial.collision import scene_collision
    from sim.serial.dataset import reading_columns
    from study.identification.serial_model import measured_setup

    cell = tmp_path / "cell.xml"
    cell.write_text('<mujoco><worldbody><geom name="wall" type="box" pos="0.8 0 0.5" '
                    'size="0.05 2 1"/></worldbody></mujoco>')
    out = tmp_path / "plan"
    assert main(["plan", "--robot", "ur10", "--poses", "12", "--pool", "40", "--scene",
                 str(cell), "--out", str(out)]) == 0
    meta = json.loads((out / "plan.json").read_text())
    assert meta["scene"] == str(cell.resolve())
    arm, _ = measured_setup(meta["robot"], meta["base"], meta["tool"], None, "pose")
    checker = scene_collision(meta["robot"], arm.seen.chain, cell)
    assert checker.colliding(np.zeros((1, arm.seen.chain.n_joints)))[0]     # arm in the wall
    q = np.radians(pd.read_csv(out / "plan.csv")[reading_columns(arm.seen)].to_numpy())
    assert not checker.colliding(q).any()
    random = arm.seen.sample_joints(200, np.random.default_rng(0))
    assert checker.colliding(random).sum() > arm.colliding(random).sum()   # the wall matters
    empty = tmp_path / "empty.xml"
    empty.write_text("<mujoco><worldbody/></mujoco>")
    capsys.readouterr()
    assert main(["plan", "--robot", "ur10", "--poses", "8", "--pool", "20", "--scene",
                 str(empty), "--out", str(tmp_path / "p2")]) == 2
    assert "no geometry" in capsys.readouterr().err


def test_plan_chooses_from_the_users_own_candidates(tmp_path, capsys):
    """Random joint values as a user's file: unseen ones counted, pool ids are file rows."""
    from sim.scenarios import get_scenario
    from sim.serial.dataset import reading_columns
    from study.identification.serial_model import measured_setup

    pytest.importorskip("cmeel", reason="example-robot-data (the robots extra) is missing")
    from sim.serial.examples import example_robot

    path, base, tool = example_robot("ur10")
    arm, _ = measured_setup(str(path), base, tool, None, "pose")
    rng = np.random.default_rng(5)
    q = arm.seen.sample_joints(400, rng)
    columns = reading_columns(arm.seen)
    file = tmp_path / "mine.csv"
    pd.DataFrame(np.degrees(q), columns=columns).assign(note="x").to_csv(file, index=False)
    seen = arm.measure(np.zeros(arm.seen.n_errors), q, get_scenario("clean"), rng, 0.0)
    usable = seen.index[~arm.colliding(seen.q)]
    out = tmp_path / "plan"
    assert main(["plan", "--robot", "ur10", "--poses", "10", "--candidates", str(file),
                 "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    meta = json.loads((out / "plan.json").read_text())
    left = meta["candidates"]
    assert left["rows"] == 400 and left["not_seen"] == 400 - len(seen.q)
    assert left["colliding"] == len(seen.q) - len(usable) and "out of the tracker" in printed
    table = pd.read_csv(out / "plan.csv")
    assert set(table["pool_id"]) <= set(usable.tolist())
    np.testing.assert_allclose(np.radians(table[columns].to_numpy()),
                               q[table["pool_id"].to_numpy()], atol=1e-9)
    # too few usable, or a value outside the limits: one line, nothing written
    assert main(["plan", "--robot", "ur10", "--poses", str(len(usable) + 1), "--candidates",
                 str(file), "--out", str(tmp_path / "no")]) == 2
    assert "candidates are usable" in capsys.readouterr().err
    bad = pd.DataFrame(np.degrees(q[:3]), columns=columns)
    bad.iloc[1, 2] = 720.0
    bad.to_csv(tmp_path / "bad.csv", index=False)
    assert main(["plan", "--robot", "ur10", "--poses", "2", "--candidates",
                 str(tmp_path / "bad.csv"), "--out", str(tmp_path / "no")]) == 2
    err = capsys.readouterr().err
    assert "row 3 (the header is row 1): joint 'elbow_joint' at" in err
    assert "outside its limits" in err
    assert not (tmp_path / "no").exists()


def test_plan_by_ia_is_optimal_for_the_plans_own_prediction(tmp_path, capsys):
    """Exhaustive by IA: no other criterion's plan on the same candidates predicts less."""
    for criterion in ("IA", "O1", "O5"):
        assert main(["plan", "--robot", "ur10", "--poses", "10", "--pool", "16", "--search",
                     "exhaustive", "--criterion", criterion,
                     "--out", str(tmp_path / criterion)]) == 0
    predicted = {}
    for criterion in ("IA", "O1", "O5"):
        meta = json.loads((tmp_path / criterion / "plan.json").read_text())
        rms = meta["predicted_rms"]
        predicted[criterion] = np.hypot(rms["translation_mm"], rms["rotation_deg"])
        if criterion == "IA":                 # its value is that prediction (1 deg = 1 mm)
            assert meta["value"] == pytest.approx(predicted["IA"], rel=1e-6)
    assert predicted["IA"] <= min(predicted["O1"], predicted["O5"]) * (1 + 1e-9)


def test_plan_by_ga_has_the_smallest_predicted_worst_error(tmp_path, capsys):
    """Exhaustive by GA: no other criterion's plan on the same candidates predicts a smaller
    worst error (the plan's own noise model and region), and its value is that error."""
    from sim.serial.dataset import reading_columns
    from sim.serial.examples import example_robot
    from study.identification.serial_model import measured_setup
    from study.selection.accuracy import accuracy_design
    from study.selection.plan import PREDICTION_SIGMA, planning_blocks, prediction_poses

    path, base, tool = example_robot("ur10")
    arm, model = measured_setup(str(path), base, tool, None, "pose")
    sigma = np.array([PREDICTION_SIGMA[0]] * 3 + [PREDICTION_SIGMA[1]] * 3)
    region = planning_blocks(model, prediction_poses(model))
    worst = {}
    for criterion in ("GA", "IA", "O1"):
        assert main(["plan", "--robot", "ur10", "--poses", "8", "--pool", "12", "--search",
                     "exhaustive", "--criterion", criterion,
                     "--out", str(tmp_path / criterion)]) == 0
        table = pd.read_csv(tmp_path / criterion / "plan.csv")
        q = np.radians(table[list(reading_columns(arm.seen))].to_numpy())
        design = accuracy_design(planning_blocks(model, q) / sigma[None, :, None], region, "m")
        worst[criterion] = design.predicted(np.arange(8))[1]
    value = json.loads((tmp_path / "GA" / "plan.json").read_text())["value"]
    assert value == pytest.approx(worst["GA"], rel=1e-6)
    assert worst["GA"] <= min(worst["IA"], worst["O1"]) * (1 + 1e-9)
    capsys.readouterr()
    assert main(["plan", "--robot", "ur10", "--poses", "8", "--pool", "12", "--criterion",
                 "GA", "--search", "greedy", "--out", str(tmp_path / "no")]) == 2
    assert "not greedy" in capsys.readouterr().err and not (tmp_path / "no").exists()
