"""Hostile files, generated: every kind of file the harness reads, broken one way at a time.

A platform data set (``poses.csv``, ``verification.csv``, ``truth.json``), a serial data set
(the same plus ``robot.json``), a URDF and an MJCF robot, an NDI Track export with its
encoder log, and a blocks ``.npy``: each is copied, broken in one place (a cell, a column,
a key, an element, a dtype), and read by every command that reads it. Each case must end in
one line ``error: ...`` with exit status 2 within 10 s, and change or create nothing.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import re
import shutil
import signal
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from study.cli import main

Edit = Callable[[Path], None]


# ----------------------------------------------------------------------------- file edits
def _rows(path: Path) -> list[list[str]]:
    return list(csv.reader(io.StringIO(path.read_text())))


def _write_rows(path: Path, rows: list[list[str]]) -> None:
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\n").writerows(rows)
    path.write_text(buffer.getvalue())


def set_cell(name: str, column: str, value: str, row: int = 2) -> Edit:
    """Set one cell (``row`` as a spreadsheet numbers it: the header is row 1)."""
    def edit(root: Path) -> None:
        rows = _rows(root / name)
        rows[row - 1][rows[0].index(column)] = value
        _write_rows(root / name, rows)
    return edit


def shift_column(name: str, column: str, delta: float, row: int = 2) -> Edit:
    def edit(root: Path) -> None:
        rows = _rows(root / name)
        k = rows[0].index(column)
        rows[row - 1][k] = repr(float(rows[row - 1][k]) + delta)
        _write_rows(root / name, rows)
    return edit


def repeat_first_id(name: str) -> Edit:
    def edit(root: Path) -> None:
        set_cell(name, "id", _rows(root / name)[1][0], row=3)(root)
    return edit


def drop_column(name: str, column: str) -> Edit:
    def edit(root: Path) -> None:
        rows = _rows(root / name)
        k = rows[0].index(column)
        _write_rows(root / name, [r[:k] + r[k + 1:] for r in rows])
    return edit


def edit_rows(name: str, change: Callable[[list[list[str]]], list[list[str]]]) -> Edit:
    def edit(root: Path) -> None:
        _write_rows(root / name, change(_rows(root / name)))
    return edit


def write_text(name: str, text: str | bytes) -> Edit:
    def edit(root: Path) -> None:
        if isinstance(text, bytes):
            (root / name).write_bytes(text)
        else:
            (root / name).write_text(text)
    return edit


def edit_json(name: str, change: Callable[[dict], object]) -> Edit:
    def edit(root: Path) -> None:
        doc = json.loads((root / name).read_text())
        (root / name).write_text(json.dumps(change(doc)))
    return edit


def replace_text(name: str, old: str, new: str) -> Edit:
    def edit(root: Path) -> None:
        text = (root / name).read_text()
        assert old in text, (name, old)
        (root / name).write_text(text.replace(old, new, 1))
    return edit


def nan_value(name: str, key: str) -> Edit:
    """Write the JSON literal ``NaN`` (Python's json reads it) as the value of ``key``."""
    def edit(root: Path) -> None:
        text = (root / name).read_text()
        new = re.sub(rf'("{key}": )[-0-9.eE+]+', r"\1NaN", text, count=1)
        assert new != text, (name, key)
        (root / name).write_text(new)
    return edit


def save_array(name: str, make: Callable[[np.ndarray], np.ndarray]) -> Edit:
    def edit(root: Path) -> None:
        good = np.load(root / name)
        np.save(root / name, make(good), allow_pickle=True)
    return edit


def _set(doc: dict, key: str, value: object) -> dict:
    return {**doc, key: value}


def _without(doc: dict, key: str) -> dict:
    return {k: v for k, v in doc.items() if k != key}


# ----------------------------------------------------------------------------- the world
URDF = ('<robot name="arm"><link name="l0"/><link name="l1"/><link name="l2"/>'
        '<link name="l3"/>'
        '<joint name="j1" type="revolute"><parent link="l0"/><child link="l1"/>'
        '<origin xyz="0 0 0.2" rpy="0 0 0"/><axis xyz="0 0 1"/>'
        '<limit lower="-2" upper="2" effort="1" velocity="1"/></joint>'
        '<joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>'
        '<origin xyz="0 0 0.3" rpy="0 0 0"/><axis xyz="0 1 0"/>'
        '<limit lower="-2" upper="2" effort="1" velocity="1"/></joint>'
        '<joint name="j3" type="revolute"><parent link="l2"/><child link="l3"/>'
        '<origin xyz="0.3 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>'
        '<limit lower="-2" upper="2" effort="1" velocity="1"/></joint></robot>')

MJCF = ('<mujoco><worldbody><body name="b0" pos="0 0 0.2">'
        '<joint name="j1" type="hinge" axis="0 0 1" range="-2 2"/>'
        '<geom type="capsule" size="0.02" fromto="0 0 0 0 0 0.3" mass="1"/>'
        '<body name="b1" pos="0 0 0.3"><joint name="j2" type="hinge" axis="0 1 0" '
        'range="-2 2"/><geom type="capsule" size="0.02" fromto="0 0 0 0.3 0 0" mass="1"/>'
        '<body name="b2" pos="0.3 0 0"><joint name="j3" type="hinge" axis="0 1 0" '
        'range="-2 2"/><geom size="0.02" mass="0.5"/></body></body></body></worldbody>'
        '</mujoco>')

NDI_HEADER = ["Port", "Frame", "Q0", "Qx", "Qy", "Qz", "Tx", "Ty", "Tz", "Error", "State"]


@pytest.fixture(scope="module")
def world(tmp_path_factory) -> Path:
    """The pristine files every case starts from (copied per case)."""
    root = tmp_path_factory.mktemp("pristine")
    assert main(["simulate", "--poses", "12", "--verification", "4", "--seed", "3",
                 "--out", str(root / "pds")]) == 0
    assert main(["simulate", "--robot", "ur10", "--poses", "12", "--verification", "4",
                 "--out", str(root / "sds")]) == 0
    (root / "arm.urdf").write_text(URDF)
    (root / "arm.xml").write_text(MJCF)
    poses = _rows(root / "pds" / "poses.csv")
    head = poses[0]
    ndi = [NDI_HEADER]
    encoders = [["frame", "j1_deg", "j2_deg", "j4_deg", "j5_deg"]]
    for k, row in enumerate(poses[1:], start=100):
        cell = dict(zip(head, row, strict=True))
        ndi.append(["1", str(k), *(cell[c] for c in ("q0", "qx", "qy", "qz", "tx_mm",
                                                     "ty_mm", "tz_mm", "error_mm")), "OK"])
        encoders.append([str(k), *(cell[c] for c in ("j1_deg", "j2_deg", "j4_deg",
                                                     "j5_deg"))])
    _write_rows(root / "ndi.csv", ndi)
    _write_rows(root / "enc.csv", encoders)
    np.save(root / "blocks.npy", np.random.default_rng(0).standard_normal((12, 6, 5)))
    return root


# ----------------------------------------------------------------------------- the cases
PDS_COMMANDS = (["calibrate", "{root}/pds"], ["select", "{root}/pds", "-k", "6"])
SDS_COMMANDS = (["calibrate", "{root}/sds"], ["select", "{root}/sds", "-k", "8"])
URDF_COMMANDS = (["model", "--robot", "{root}/arm.urdf", "--base", "l0", "--tool", "l3"],
                 ["blocks", "--robot", "{root}/arm.urdf", "--base", "l0", "--tool", "l3",
                  "--poses", "20", "--out", "{root}/new.npy"])
MJCF_COMMANDS = (["model", "--robot", "{root}/arm.xml", "--base", "world", "--tool", "b2"],
                 ["simulate", "--robot", "{root}/arm.xml", "--base", "world", "--tool",
                  "b2", "--poses", "12", "--out", "{root}/new"])
NDI_COMMAND = ["import-ndi", "{root}/ndi.csv", "{root}/enc.csv", "--out", "{root}/new"]
BLOCKS_COMMANDS = tuple(["select", "--blocks", "{root}/blocks.npy", "-k", "6", "--search",
                         search, "--criterion", criterion]
                        for search, criterion in (("greedy", "O1"), ("exact", "O3"),
                                                  ("exchange", "O5")))

PLATFORM_NUMERIC = ("id", "j1_deg", "j2_deg", "j4_deg", "j5_deg", "tx_mm", "ty_mm", "tz_mm",
                    "q0", "qx", "qy", "qz", "error_mm")


def _platform_table_edits(name: str) -> list[tuple[str, Edit]]:
    edits: list[tuple[str, Edit]] = []
    for column in PLATFORM_NUMERIC:
        for value in ("nan", "abc", ""):
            edits.append((f"{column}={value!r}", set_cell(name, column, value)))
        edits.append((f"no {column}", drop_column(name, column)))
    return [
        *edits,
        ("empty file", write_text(name, "")),
        ("header only", edit_rows(name, lambda rows: rows[:1])),
        ("binary", write_text(name, b"\x00\xff\xfe garbage \x00" * 20)),
        ("short row", edit_rows(name, lambda rows: [rows[0], rows[1][:-3], *rows[2:]])),
        ("long row", edit_rows(name, lambda rows: [rows[0], rows[1] + ["1", "2"],
                                                   *rows[2:]])),
        ("zero quaternion", lambda root: [set_cell(name, c, "0")(root)
                                          for c in ("q0", "qx", "qy", "qz")]),
        ("quaternion norm 2", lambda root: [set_cell(name, c, "1")(root)
                                            for c in ("q0", "qx", "qy", "qz")]),
        ("negative fit error", set_cell(name, "error_mm", "-0.1")),
        ("tx 1e300", set_cell(name, "tx_mm", "1e300")),
        ("angle 400 deg", set_cell(name, "j2_deg", "400")),
        ("fractional id", set_cell(name, "id", "1.5")),
        ("negative id", set_cell(name, "id", "-1")),
        ("repeated id", repeat_first_id(name)),
        ("repeated column", edit_rows(name, lambda rows: [
            [*rows[0][:-1], rows[0][1]], *rows[1:]])),
        ("partial markers", drop_column(name, "m3z_mm")),
        ("marker nan", set_cell(name, "m2y_mm", "nan")),
        ("marker text", set_cell(name, "m1x_mm", "left")),
        ("non-rigid markers", shift_column(name, "m1x_mm", 40.0)),
    ]


def _cases() -> list[tuple[str, Edit, list[str]]]:
    cases: list[tuple[str, Edit, list[str]]] = []

    def add(prefix: str, edits: list[tuple[str, Edit]], commands) -> None:
        for label, edit in edits:
            for command in commands:
                words = " ".join(p for p in command if "{root}" not in p)
                cases.append((f"{prefix} {label} | {words}", edit, command))

    # the platform data set: every numeric cell and column of poses.csv through calibrate;
    # the structural ones also through select
    table = _platform_table_edits("pds/poses.csv")
    add("poses.csv", table[:52], PDS_COMMANDS[:1])
    add("poses.csv", table[52:], PDS_COMMANDS)
    add("verification.csv", [e for e in _platform_table_edits("pds/verification.csv")
                             if e[0] in ("tx_mm='nan'", "no q0", "non-rigid markers",
                                         "partial markers")],
        PDS_COMMANDS[:1])
    truth = "pds/truth.json"
    add("truth.json", [
        ("not json", write_text(truth, "{true: 1")),
        ("a list", write_text(truth, "[1, 2]")),
        *((f"no {key}", edit_json(truth, lambda d, key=key: _without(d, key)))
          for key in ("scenario", "seed", "true", "nominal")),
        ("NaN parameter", nan_value(truth, "a1")),
        ("text parameter", edit_json(truth, lambda d: {**d, "true": {
            **d["true"], next(iter(d["true"])): "12"}})),
        ("huge parameter", edit_json(truth, lambda d: {**d, "true": {
            **d["true"], next(iter(d["true"])): 1e200}})),
        ("unknown parameter", edit_json(truth, lambda d: {**d, "true": {
            **d["true"], "j9_x_mm": 1.0}})),
        ("unknown extra error", edit_json(truth, lambda d: {**d, "extra_errors": {
            **d.get("extra_errors", {}), "gremlins": 1}})),
        ("extra error shape", edit_json(truth, lambda d: {**d, "extra_errors": {
            **d.get("extra_errors", {}), "j1_tilt_deg": [1, 2, 3]}})),
        ("seed -1", edit_json(truth, lambda d: _set(d, "seed", -1))),
        ("seed 1.5", edit_json(truth, lambda d: _set(d, "seed", 1.5))),
        ("scenario 3", edit_json(truth, lambda d: _set(d, "scenario", 3))),
        ("noise -1", edit_json(truth, lambda d: _set(d, "noise_scale", -1))),
    ], PDS_COMMANDS[:1])
    # the serial data set
    settings, struth, sposes = "sds/robot.json", "sds/truth.json", "sds/poses.csv"
    add("robot.json", [
        ("not json", write_text(settings, "robot: ur10")),
        ("a list", write_text(settings, "[]")),
        ("no robot", edit_json(settings, lambda d: _without(d, "robot"))),
        ("robot missing", edit_json(settings, lambda d: _set(d, "robot", "/nowhere.urdf"))),
        ("robot 7", edit_json(settings, lambda d: _set(d, "robot", 7))),
        ("unknown base", edit_json(settings, lambda d: _set(d, "base", "floor"))),
        ("unknown tool", edit_json(settings, lambda d: _set(d, "tool", "hand"))),
        ("measure wrong", edit_json(settings, lambda d: _set(d, "measure", "orientation"))),
        ("tool offset 2", edit_json(settings, lambda d: _set(d, "tool_offset_m", [0, 1]))),
        ("tool offset text", edit_json(settings, lambda d: _set(d, "tool_offset_m",
                                                                ["a", 0, 0]))),
        ("tool offset huge", edit_json(settings, lambda d: _set(d, "tool_offset_m",
                                                                [1e200, 0, 0]))),
        ("seed -1", edit_json(settings, lambda d: _set(d, "seed", -1))),
        ("scenario 3", edit_json(settings, lambda d: _set(d, "scenario", 3))),
        ("noise nan", nan_value(settings, "noise_scale")),
    ], SDS_COMMANDS)
    add("serial truth.json", [
        ("a list", write_text(struth, "[]")),
        ("not json", write_text(struth, "{")),
        ("no errors", edit_json(struth, lambda d: _without(d, "errors"))),
        ("errors short", edit_json(struth, lambda d: _set(d, "errors", d["errors"][:-1]))),
        ("errors text", edit_json(struth, lambda d: _set(d, "errors",
                                                         ["x", *d["errors"][1:]]))),
        ("errors NaN", edit_json(struth, lambda d: _set(d, "errors",
                                                        [float("nan"), *d["errors"][1:]]))),
        ("errors huge", edit_json(struth, lambda d: _set(d, "errors",
                                                         [1e200, *d["errors"][1:]]))),
    ], SDS_COMMANDS[:1])
    add("serial poses.csv", [
        ("no joint column", drop_column(sposes, "elbow_joint_deg")),
        ("joint nan", set_cell(sposes, "elbow_joint_deg", "nan")),
        ("joint text", set_cell(sposes, "elbow_joint_deg", "up")),
        ("joint 1e5 deg", set_cell(sposes, "elbow_joint_deg", "1e5")),
        ("tz nan", set_cell(sposes, "tz_mm", "nan")),
        ("no qx", drop_column(sposes, "qx")),
        ("header only", edit_rows(sposes, lambda rows: rows[:1])),
        ("repeated id", repeat_first_id(sposes)),
        ("quaternion norm 3", set_cell(sposes, "q0", "3")),
    ], SDS_COMMANDS)
    # robot files
    urdf = "arm.urdf"
    add("urdf", [
        ("empty", write_text(urdf, "")),
        ("not xml", write_text(urdf, "<robot name='x'><link")),
        ("not a robot", write_text(urdf, "<html><body/></html>")),
        ("origin text", replace_text(urdf, 'xyz="0 0 0.3"', 'xyz="a b c"')),
        ("origin two numbers", replace_text(urdf, 'xyz="0 0 0.3"', 'xyz="0 0.3"')),
        ("origin nan", replace_text(urdf, 'xyz="0 0 0.3"', 'xyz="0 nan 0.3"')),
        ("rpy inf", replace_text(urdf, 'rpy="0 0 0"', 'rpy="0 inf 0"')),
        ("axis nan", replace_text(urdf, 'axis xyz="0 1 0"', 'axis xyz="nan 1 0"')),
        ("axis four numbers", replace_text(urdf, 'axis xyz="0 1 0"', 'axis xyz="0 1 0 0"')),
        ("limit reversed", replace_text(urdf, 'lower="-2" upper="2"', 'lower="2" upper="-2"')),
        ("limit text", replace_text(urdf, 'lower="-2"', 'lower="low"')),
        ("limit nan", replace_text(urdf, 'upper="2"', 'upper="nan"')),
        ("joint type", replace_text(urdf, 'type="revolute"', 'type="spherical"')),
        ("joint without child", replace_text(urdf, '<child link="l2"/>', '')),
        ("unknown parent link", replace_text(urdf, '<parent link="l1"/>',
                                             '<parent link="l9"/>')),
        ("joint without name", replace_text(urdf, 'name="j2" ', '')),
        ("floating joint", replace_text(urdf, 'type="revolute"', 'type="floating"')),
    ], URDF_COMMANDS)
    mjcf = "arm.xml"
    add("mjcf", [
        ("empty", write_text(mjcf, "")),
        ("not xml", write_text(mjcf, "<mujoco><worldbody>")),
        ("axis nan", replace_text(mjcf, 'axis="0 1 0" range', 'axis="nan 1 0" range')),
        ("axis zero", replace_text(mjcf, 'axis="0 1 0" range', 'axis="0 0 0" range')),
        ("pos text", replace_text(mjcf, 'pos="0 0 0.3"', 'pos="up"')),
        ("pos huge", replace_text(mjcf, 'pos="0 0 0.3"', 'pos="0 0 1e200"')),
        ("range text", replace_text(mjcf, 'range="-2 2"', 'range="a b"')),
        ("ball joint", replace_text(mjcf, 'type="hinge" axis="0 1 0"', 'type="ball"')),
        ("free joint", replace_text(mjcf, '<joint name="j1" type="hinge" axis="0 0 1" '
                                          'range="-2 2"/>', '<freejoint name="j1"/>')),
        ("unknown element", replace_text(mjcf, "<worldbody>", "<gremlin/><worldbody>")),
        ("mass negative", replace_text(mjcf, 'mass="0.5"', 'mass="-1"')),
    ], MJCF_COMMANDS)
    # NDI export and encoder log
    ndi, enc = "ndi.csv", "enc.csv"
    add("ndi", [
        ("fractional frame", set_cell(ndi, "Frame", "100.5")),
        ("frame missing", set_cell(ndi, "Frame", "")),
        ("frame inf", set_cell(ndi, "Frame", "inf")),
        ("frame nan", set_cell(ndi, "Frame", "nan")),
        ("frame negative", set_cell(ndi, "Frame", "-3")),
        ("frame 1e300", set_cell(ndi, "Frame", "1e300")),
        ("frame repeated", set_cell(ndi, "Frame", "101")),
        ("no frame column", edit_rows(ndi, lambda rows: [[c.replace("Frame", "Tick")
                                                          for c in rows[0]], *rows[1:]])),
        ("no tool block", drop_column(ndi, "Qz")),
        ("short row", edit_rows(ndi, lambda rows: [rows[0], rows[1][:-2], *rows[2:]])),
        ("text translation", set_cell(ndi, "Tx", "far")),
        ("quaternion half", lambda root: [set_cell(ndi, c, "0.25")(root)
                                          for c in ("Q0", "Qx", "Qy", "Qz")]),
        ("every transform missing", edit_rows(ndi, lambda rows: [
            rows[0], *[[*r[:6], "MISSING", *r[7:]] for r in rows[1:]]])),
        ("empty", write_text(ndi, "")),
        ("binary", write_text(ndi, b"\x89PNG\r\n\x1a\n\x00\x00")),
        ("encoder frame fractional", set_cell(enc, "frame", "100.5")),
        ("encoder frame repeated", set_cell(enc, "frame", "101")),
        ("encoder frame text", set_cell(enc, "frame", "first")),
        ("encoder reading nan", set_cell(enc, "j2_deg", "nan")),
        ("encoder reading text", set_cell(enc, "j2_deg", "x")),
        ("encoder reading 1e9", set_cell(enc, "j2_deg", "1e9")),
        ("encoder no column", drop_column(enc, "j4_deg")),
        ("encoder header only", edit_rows(enc, lambda rows: rows[:1])),
        ("encoder frames elsewhere", edit_rows(enc, lambda rows: [
            rows[0], *[[str(int(r[0]) + 1000), *r[1:]] for r in rows[1:]]])),
    ], [NDI_COMMAND])
    # blocks arrays
    blocks = "blocks.npy"
    add("blocks", [
        ("1e150", save_array(blocks, lambda b: b * 1e150)),
        ("1e300 in one", save_array(blocks, lambda b: np.where(b == b.flat[7], 1e300, b))),
        ("1e-300", save_array(blocks, lambda b: b * 1e-300)),
        ("1e-90", save_array(blocks, lambda b: b * 1e-90)),
        ("1e60", save_array(blocks, lambda b: b * 1e60)),
        ("one column 1e-12", save_array(blocks, lambda b: b * [1, 1, 1, 1, 1e-12])),
        ("float128", save_array(blocks, lambda b: b.astype(np.longdouble))),
        ("complex", save_array(blocks, lambda b: b.astype(complex))),
        ("text", save_array(blocks, lambda b: b.astype(str))),
        ("objects", save_array(blocks, lambda b: b.astype(object))),
        ("bool", save_array(blocks, lambda b: b > 0)),
        ("structured", save_array(blocks, lambda b: np.zeros(12, dtype=[("a", float)]))),
        ("2-d", save_array(blocks, lambda b: b[:, 0])),
        ("4-d", save_array(blocks, lambda b: b[None])),
        ("no rows", save_array(blocks, lambda b: b[:, :0])),
        ("no parameters", save_array(blocks, lambda b: b[:, :, :0])),
        ("nan", save_array(blocks, lambda b: np.where(b == b.flat[3], np.nan, b))),
        ("inf", save_array(blocks, lambda b: np.where(b == b.flat[3], np.inf, b))),
        ("zeros", save_array(blocks, lambda b: np.zeros_like(b))),
        ("truncated", lambda root: (root / blocks).write_bytes(
            (root / blocks).read_bytes()[:200])),
    ], BLOCKS_COMMANDS)
    return cases


CASES = _cases()


def test_there_are_at_least_120_generated_file_cases():
    assert len(CASES) >= 120
    assert len({name for name, _, _ in CASES}) == len(CASES)


def _checksums(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


class _TimedOutError(Exception):
    """The hang guard's alarm."""


@pytest.mark.parametrize(("name", "edit", "command"), CASES, ids=[c[0] for c in CASES])
def test_a_broken_file_is_one_clean_line(world, tmp_path, capsys, monkeypatch, name, edit,
                                         command):
    root = tmp_path / "w"
    shutil.copytree(world, root, symlinks=True)
    edit(root)
    monkeypatch.chdir(root)
    before = _checksums(root)
    argv = [part.replace("{root}", str(root)) for part in command]

    def timed_out(*_):
        raise _TimedOutError
    previous = signal.signal(signal.SIGALRM, timed_out)
    signal.alarm(10)                       # a hang guard: none of these may take 10 s
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            code = main(argv)
    except _TimedOutError:
        pytest.fail(f"{name}: no answer within 10 s")
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    shown = [str(w.message) for w in caught if issubclass(w.category, RuntimeWarning | UserWarning)]
    assert not shown, (name, shown)        # the command line would print them as more lines
    captured = capsys.readouterr()
    assert code == 2, (name, captured.out[-300:], captured.err[-600:])
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), (name, captured.err[-600:])
    assert _checksums(root) == before, name
    assert not (root / "new").exists() and not (root / "new.npy").exists(), name
    assert not (root / "MUJOCO_LOG.TXT").exists(), name
