"""A serial robot's calibrated errors written back into its own URDF.

The fitted errors live in the chain's internal frames: frame ``j`` is joint ``j``'s URDF
frame rotated by ``A_j = z_to(axis_j)`` (so that its axis is local z), and its error
``E_j = T(tx, ty, tz) Rx(rx) Ry(ry) Rz(rz)`` acts there, after the fixed transforms that lead
to the joint and before its motion. In the URDF's own frames the same error is
``C_j = A_j E_j A_j^-1`` after the joint's origin, so the calibrated origin is
``O_j C_j`` (position and roll-pitch-yaw rewritten; the axis, limits and every other element
stay as they were, comments too).

Two errors are not the robot's: the first frame's absorbs where the robot stands in the
tracker's frame, and the tool frame's where the measured point sits on the flange. They are
written as frames of their own, so the robot's tree keeps its root: a link ``tracker`` fixed
to the base link (the tracker's pose in the base frame, as ROS robot_calibration writes a
camera frame) and a link ``<tool>_measured`` fixed to the tool link (the tool offset and the
tool frame's error). The calibrated model's poses, in the tracker frame, are then
``inv(base -> tracker) (base -> <tool>_measured)`` of the exported file
(``tests/test_export.py``: to 1e-9 m with the harness's loader and with MuJoCo's URDF
import).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from sim.serial.robot import SerialRobot
from sim.serial.spec import rpy_matrix, transform, z_to
from sim.transforms import axis_rotation

#: Names of the two frames the export adds (a suffix is appended if the file has them).
TRACKER_LINK = "tracker"
MEASURED_SUFFIX = "_measured"


def error_transform(e: np.ndarray) -> np.ndarray:
    """``T(tx, ty, tz) Rx(rx) Ry(ry) Rz(rz)`` of one frame's six errors (m, rad), (4, 4)."""
    r = axis_rotation(0, e[3]) @ axis_rotation(1, e[4]) @ axis_rotation(2, e[5])
    return transform(np.asarray(e[:3], dtype=float), r[:3, :3])


def matrix_rpy(r: np.ndarray) -> np.ndarray:
    """URDF roll-pitch-yaw of a rotation matrix: the inverse of ``rpy_matrix`` (3,), rad."""
    pitch = np.arctan2(-r[2, 0], np.hypot(r[0, 0], r[1, 0]))
    if np.hypot(r[0, 0], r[1, 0]) < 1e-12:          # pitch +-90 deg: roll and yaw share an axis
        return np.array([np.arctan2(-r[1, 2], r[1, 1]), pitch, 0.0])
    return np.array([np.arctan2(r[2, 1], r[2, 2]), pitch, np.arctan2(r[1, 0], r[0, 0])])


def origin_of(joint: ET.Element) -> np.ndarray:
    """A URDF ``<joint>``'s origin as a 4 x 4 transform (m); identity without one."""
    origin = joint.find("origin")
    xyz = [float(v) for v in (origin.get("xyz", "0 0 0") if origin is not None
                              else "0 0 0").split()]
    rpy = [float(v) for v in (origin.get("rpy", "0 0 0") if origin is not None
                              else "0 0 0").split()]
    return transform(np.array(xyz), rpy_matrix(np.array(rpy)))


def _set_origin(joint: ET.Element, matrix: np.ndarray) -> None:
    origin = joint.find("origin")
    if origin is None:
        origin = ET.SubElement(joint, "origin")
    origin.set("xyz", " ".join(repr(float(v)) for v in matrix[:3, 3]))
    origin.set("rpy", " ".join(repr(float(v)) for v in matrix_rpy(matrix[:3, :3])))


def _free_name(taken: set[str], name: str) -> str:
    out, k = name, 1
    while out in taken:
        k += 1
        out = f"{name}_{k}"
    return out


def calibrated_urdf(nominal: SerialRobot, seen: SerialRobot, errors: np.ndarray,
                    ) -> tuple[ET.ElementTree[ET.Element], str, str]:
    """The robot's URDF with the calibrated ``errors`` (m, rad; ``6 (J + 1)``) written in.

    Parameters
    ----------
    nominal : SerialRobot
        The URDF's chain from the base link to the tool link, as the file has it (no tool
        offset).
    seen : SerialRobot
        The chain the errors belong to: the same joints, seen from the tracker frame and
        ending at the measured point (marker body or offset point).
    errors : ndarray, shape (6 (J + 1),)
        The calibrated frame errors of ``seen``.

    Returns
    -------
    tree : xml.etree.ElementTree.ElementTree
        The edited document (write it with :func:`write_urdf`).
    tracker, tool : str
        The added links: the tracker frame (a fixed child of the base link) and the
        measured point (a fixed child of the tool link).

    Raises
    ------
    ValueError
        The robot is not a URDF, the two chains differ, or the errors are not
        ``6 (J + 1)`` finite numbers.
    """
    if [j.name for j in seen.chain.joints] != [j.name for j in nominal.chain.joints]:
        raise ValueError("the measured chain's joints are not the URDF chain's")
    source = Path(nominal.chain.source)
    if source.suffix.lower() != ".urdf":
        raise ValueError(f"export --format urdf needs a URDF robot; {source.name} is not one")
    errors = np.asarray(errors, dtype=float)
    if errors.shape != (nominal.n_errors,) or not np.all(np.isfinite(errors)):
        raise ValueError(f"errors must be {nominal.n_errors} finite numbers")
    tree: ET.ElementTree[ET.Element] = ET.parse(
        source, parser=ET.XMLParser(target=ET.TreeBuilder(insert_comments=True)))
    root = tree.getroot()
    joints = {j.get("name", ""): j for j in root.findall("joint")}
    chain = nominal.chain
    for index, joint in enumerate(chain.joints):
        element = joints[joint.name]
        axis_element = element.find("axis")
        axis = np.array([float(v) for v in (axis_element.get("xyz", "1 0 0")
                                            if axis_element is not None else "1 0 0").split()])
        if index == 0:                     # the robot's place in the tracker frame, on its own
            base_in_tracker = (seen.chain.joints[0].origin @ error_transform(errors[:6])
                               @ np.linalg.inv(joint.origin))
            continue
        align = transform(np.zeros(3), z_to(axis))
        correction = align @ error_transform(errors[6 * index:6 * index + 6]) @ np.linalg.inv(
            align)
        _set_origin(element, origin_of(element) @ correction)
    links = {link.get("name", "") for link in root.findall("link")}
    tracker_link = _free_name(links, TRACKER_LINK)
    measured_link = _free_name(links | {tracker_link}, chain.tool + MEASURED_SUFFIX)
    for name in (tracker_link, measured_link):
        ET.SubElement(root, "link", {"name": name})
    added = ET.SubElement(root, "joint", {"name": _free_name(set(joints), f"{chain.base}_to_"
                                                             f"{tracker_link}"), "type": "fixed"})
    ET.SubElement(added, "parent", {"link": chain.base})
    ET.SubElement(added, "child", {"link": tracker_link})
    _set_origin(added, np.linalg.inv(base_in_tracker))
    # the measured point on the tool link: tool offset, marker mount and tool frame error
    on_tool = (np.linalg.inv(chain.tool_transform) @ seen.chain.tool_transform
               @ error_transform(errors[-6:]))
    measured = ET.SubElement(root, "joint", {"name": _free_name(set(joints), f"{chain.tool}_to_"
                                                                f"{measured_link}"),
                                             "type": "fixed"})
    ET.SubElement(measured, "parent", {"link": chain.tool})
    ET.SubElement(measured, "child", {"link": measured_link})
    _set_origin(measured, on_tool)
    for element in root[-4:]:                 # the added links and joints, one per line
        element.tail = "\n"
    return tree, tracker_link, measured_link


def write_urdf(tree: ET.ElementTree[ET.Element], path: Path | str) -> None:
    """Write an edited URDF (UTF-8, with an XML declaration; the file's own layout kept)."""
    tree.write(path, encoding="utf-8", xml_declaration=True)
