"""Score any robot description against a serial data set's held-out measurements.

The nominal URDF, the harness's calibrated export and a colleague's model are compared on
the same poses (``verification.csv``, never used to fit anything):

- a description that carries the measuring frames :func:`study.cli.export` writes (a link
  ``tracker`` fixed to the base link, a link ``<tool>_measured`` fixed to the tool link) is
  scored **as written**: its poses in the tracker frame are
  ``inv(base -> tracker) (base -> <tool>_measured)``;
- any other description is **registered** first: where it stands in the tracker frame and
  where the measured point sits on its tool (the first and the tool frame's errors, 12
  parameters for pose data, 9 for positions) are fitted on the calibration pool
  (``poses.csv``), nothing else; then it is scored on the verification poses.
"""

from __future__ import annotations

import dataclasses
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np

from sim.errors import DataSetError
from sim.transforms import pose_error
from sim.units import MM_PER_M

#: Worst poses listed in the report.
WORST = 5


def _measuring_frames(path: Path, base: str, tool: str) -> np.ndarray | None:
    """``base -> tracker`` (4, 4) if the file has the export's two frames, else None."""
    from sim.serial.export import MEASURED_SUFFIX, TRACKER_LINK, origin_of

    if path.suffix.lower() != ".urdf":
        return None
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError:
        return None                              # the robot loader says what is wrong
    links = {link.get("name") for link in root.findall("link")}
    if TRACKER_LINK not in links or tool + MEASURED_SUFFIX not in links:
        return None
    for joint in root.findall("joint"):
        parent, child = joint.find("parent"), joint.find("child")
        if (parent is not None and child is not None and parent.get("link") == base
                and child.get("link") == TRACKER_LINK and joint.get("type") == "fixed"):
            return origin_of(joint)
    return None


def verify_model(directory: Path | str, model_file: Path | str) -> dict[str, Any]:
    """RMS and per-pose errors of ``model_file`` on ``directory``'s verification poses.

    Parameters
    ----------
    directory : path
        A serial robot's data set with ``verification.csv`` (and ``poses.csv`` for the
        registration of a description without measuring frames).
    model_file : path
        A URDF or MJCF file with the data set's joints (names as in ``robot.json``'s
        robot), between the same base and tool frames.

    Returns
    -------
    dict
        ``mode`` ("as written" or "registered on N poses"), ``rms`` (translation mm,
        rotation deg; None for positions), ``poses`` (id, translation_mm, rotation_deg per
        verification pose) and ``worst`` (the :data:`WORST` largest translation errors).

    Raises
    ------
    DataSetError
        No verification poses, or the description's joints are not the data set's.
    """
    from sim.dataset import load_dataset
    from sim.inputs import MAX_ROBOT_BYTES, input_file
    from sim.serial.dataset import serial_robot_of
    from sim.serial.measure import measured_chain
    from sim.serial.robot import load_robot
    from study.calibration.fit import calibrate
    from study.identification.dataset_blocks import calibration_model

    directory = Path(directory)
    model_file = input_file(model_file, "robot file", MAX_ROBOT_BYTES)
    data = load_dataset(directory)
    settings = data.robot.settings
    if settings is None:
        raise DataSetError(f"{directory} is the platform's data set: verify scores a URDF or "
                           "MJCF robot's description; `calibrate` reports the platform's "
                           "verification RMS")
    held = data.verification_arrays()
    if held is None:
        raise DataSetError(f"{directory}: no verification poses (verification.csv) to score "
                           "a model on; simulate or measure some")
    seen, model = serial_robot_of(data), calibration_model(data)
    frames = _measuring_frames(model_file, settings.base, settings.tool)
    from sim.serial.export import MEASURED_SUFFIX

    tool = settings.tool + MEASURED_SUFFIX if frames is not None else settings.tool
    try:
        offset = (None if frames is not None or settings.tool_offset_m is None
                  else np.asarray(settings.tool_offset_m, dtype=float))
        candidate = load_robot(model_file, settings.base, tool, offset)
    except (OSError, ValueError) as exc:
        raise DataSetError(f"{model_file}: cannot be scored on {directory} ({exc})") from None
    names = [j.name for j in candidate.chain.joints]
    if names != [j.name for j in seen.chain.joints]:
        raise DataSetError(f"{model_file}: its joints {names} are not the data set's "
                           f"{[j.name for j in seen.chain.joints]}")
    table = data.require_verification()
    q, measured = held
    if frames is not None:
        predicted = np.linalg.inv(frames) @ candidate.forward(q)
        mode = "as written (its tracker and measured-point frames)"
    else:
        viewed = measured_chain(candidate, settings.measure)
        ends = np.r_[0:6, (6 * candidate.chain.n_frames + np.arange(6 if settings.measure ==
                                                                    "pose" else 3))]
        register = dataclasses.replace(model, robot=viewed, kept=ends)
        pool_q, pool_measured = data.arrays()
        fit = calibrate(pool_q, pool_measured, register)
        predicted = viewed.forward(q, fit.parameters)
        mode = (f"registered on {len(data.poses)} pool poses (tracker-to-base and tool "
                f"frames, {ends.size} parameters)")
    errors = pose_error(predicted, measured)
    translation = np.linalg.norm(errors[:, :3], axis=1) * MM_PER_M
    rotation = (np.degrees(np.linalg.norm(errors[:, 3:], axis=1))
                if settings.measure == "pose" else np.full(len(q), np.nan))
    ids = table["id"].to_numpy()
    rows = [{"id": int(i), "translation_mm": float(t),
             "rotation_deg": None if np.isnan(r) else float(r)}
            for i, t, r in zip(ids, translation, rotation, strict=True)]
    worst = [rows[i] for i in np.argsort(-translation, kind="stable")[:WORST]]
    rms_r = float(np.sqrt(np.mean(rotation ** 2)))
    return {"dataset": str(directory), "model": str(model_file), "mode": mode,
            "n_poses": len(rows),
            "rms": {"translation_mm": float(np.sqrt(np.mean(translation ** 2))),
                    "rotation_deg": None if np.isnan(rms_r) else rms_r},
            "worst": worst, "poses": rows}
