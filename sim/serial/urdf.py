"""Serial chains from URDF: the kinematic tags only (meshes are not needed or read)."""

from __future__ import annotations

import logging
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from sim.inputs import farther_than
from sim.serial.spec import (
    PRISMATIC,
    REVOLUTE,
    SerialChain,
    Step,
    aligned_chain,
    rpy_matrix,
    transform,
)

log = logging.getLogger(__name__)

#: Most joints (moving or fixed) between the base and the tool a chain may have.
MAX_CHAIN_JOINTS = 64
#: Largest distance of a joint's origin from its parent frame (m).
MAX_ORIGIN_M = 100.0
#: Largest magnitude of a joint limit (rad for revolute, m for prismatic joints).
MAX_LIMIT = 1000.0

_KINDS = {"revolute": REVOLUTE, "continuous": REVOLUTE, "prismatic": PRISMATIC, "fixed": None}


def _vector(element: ET.Element | None, attribute: str, default: str, where: str) -> np.ndarray:
    """Three finite numbers from ``element``'s ``attribute``; ``where`` names it in errors."""
    text = default if element is None else element.get(attribute, default)
    try:
        values = np.array([float(v) for v in text.split()])
    except ValueError:
        values = np.array([])
    if values.shape != (3,) or not np.all(np.isfinite(values)):
        raise ValueError(f"{where} {attribute}={text!r} is not three finite numbers")
    return values


def _number(element: ET.Element, attribute: str, default: str, where: str) -> float:
    """One finite number of magnitude at most 1000 from ``element``'s ``attribute``."""
    text = element.get(attribute, default)
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not (np.isfinite(value) and abs(value) <= 1000.0):
        raise ValueError(f"{where} {attribute}={text!r} is not a finite number of at most "
                         "1000")
    return value


def _limit(limit: ET.Element, side: str, where: str) -> float:
    text = limit.get(side, "0")
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not np.isfinite(value):
        raise ValueError(f"{where} limit {side}={text!r} is not a finite number")
    return value


def load_urdf(path: str | Path, base: str, tool: str) -> SerialChain:
    """The chain from link ``base`` to link ``tool`` of a URDF file.

    Parameters
    ----------
    path : str or Path
        The URDF file.
    base, tool : str
        Link names; ``tool`` must descend from ``base``.

    Returns
    -------
    SerialChain
        Joint limits from ``<limit>`` (continuous joints: [-pi, pi]).

    Raises
    ------
    ValueError
        Unreadable XML, unknown links, no path from ``base`` to ``tool``, a joint type other
        than revolute, continuous, prismatic or fixed on that path, or empty limits (the
        message says which). Limits left out are taken as [-pi, pi], with a warning.
    """
    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise ValueError(f"{path}: not readable XML ({exc}); is it a URDF file?") from None
    if root.tag != "robot":
        raise ValueError(f"{path}: the root element is <{root.tag}>, not <robot>: not a URDF")
    links = {link.get("name") for link in root.findall("link")}
    for frame, role in ((base, "base"), (tool, "tool")):
        if frame not in links:
            raise ValueError(f"{path}: no link named {frame!r} (--{role}); links: "
                             f"{', '.join(sorted(str(n) for n in links))}")
    by_child: dict[str | None, ET.Element] = {}
    for element in root.findall("joint"):             # top level only: not <transmission>
        child = element.find("child")
        if child is not None:
            name = child.get("link")
            if name in by_child:
                raise ValueError(f"{path}: link {name!r} is the child of two joints "
                                 f"({by_child[name].get('name')!r} and "
                                 f"{element.get('name')!r}): a closed loop; a URDF must be a "
                                 "tree")
            by_child[name] = element
    path_joints: list[ET.Element] = []
    link: str | None = tool
    seen: set[str | None] = set()
    while link != base:
        if link in seen:
            raise ValueError(f"{path}: the joints above link {tool!r} form a cycle through "
                             f"{link!r}: a URDF must be a tree")
        seen.add(link)
        found = by_child.get(link)
        if found is None:
            raise ValueError(f"{path}: link {tool!r} does not descend from {base!r} (reached "
                             f"the root at {link!r}); check --base and --tool")
        path_joints.append(found)
        if len(path_joints) > MAX_CHAIN_JOINTS:
            raise ValueError(f"{path}: more than {MAX_CHAIN_JOINTS} joints between {base!r} "
                             f"and {tool!r}; a serial chain here has at most "
                             f"{MAX_CHAIN_JOINTS}")
        parent = found.find("parent")
        link = parent.get("link") if parent is not None else None
    names = [joint.get("name", "").strip() for joint in path_joints]
    if "" in names:
        child = path_joints[names.index("")].find("child")
        raise ValueError(f"{path}: the joint above link "
                         f"{child.get('link') if child is not None else '?'!r} has no name; "
                         "every joint on the chain needs one (its readings' column)")
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise ValueError(f"{path}: joint name(s) {repeated} appear twice between {base!r} and "
                         f"{tool!r}; joint names must be unique")
    steps: list[Step] = []
    mimics: dict[str, tuple[str, float, float]] = {}
    for joint in reversed(path_joints):
        name, jtype = joint.get("name", "?"), joint.get("type", "")
        where = f"{path}: joint {name!r}"
        if jtype not in _KINDS:
            raise ValueError(f"{path}: joint {name!r} has type {jtype!r}; serial chains take "
                             "revolute, continuous, prismatic or fixed joints")
        mimic = joint.find("mimic")
        if mimic is not None and _KINDS[jtype] is not None:
            master = (mimic.get("joint") or "").strip()
            if master in names:
                mimics[name] = (master, _number(mimic, "multiplier", "1", f"{where} mimic"),
                                _number(mimic, "offset", "0", f"{where} mimic"))
            else:
                log.warning("%s: joint %r mimics %r, which is not on the chain from %r to "
                            "%r; here it is an independent joint with its own reading",
                            path.name, name, master, base, tool)
        origin = joint.find("origin")
        xyz = _vector(origin, "xyz", "0 0 0", f"{where} origin")
        if farther_than(xyz, MAX_ORIGIN_M):
            raise ValueError(f"{path}: joint {name!r} origin xyz={xyz.tolist()} is more than "
                             f"{MAX_ORIGIN_M:g} m from its parent; lengths in a URDF are "
                             "metres")
        before = transform(xyz, rpy_matrix(_vector(origin, "rpy", "0 0 0", f"{where} origin")))
        axis = _vector(joint.find("axis"), "xyz", "1 0 0", f"{where} axis")
        if _KINDS[jtype] is not None and not np.linalg.norm(axis) > 1e-9:
            raise ValueError(f"{path}: joint {name!r} axis xyz={axis.tolist()} has no "
                             "direction")
        limit = joint.find("limit")
        if jtype == "continuous":
            lower, upper = -np.pi, np.pi
        elif _KINDS[jtype] is None:
            lower = upper = 0.0
        else:
            if limit is None or limit.get("lower") is None or limit.get("upper") is None:
                # URDF's default range is [0, 0], a joint that cannot move; files that leave
                # it out mean "unlimited"
                log.warning("%s: joint %r has no <limit lower= upper=>; using [-pi, pi] %s",
                            path.name, name, "(rad)" if jtype == "revolute" else "(m)")
                lower, upper = -np.pi, np.pi
            else:
                lower, upper = _limit(limit, "lower", where), _limit(limit, "upper", where)
            if not lower < upper:
                raise ValueError(f"{path}: joint {name!r} limits [{lower}, {upper}] are empty")
            if max(abs(lower), abs(upper)) > MAX_LIMIT:
                raise ValueError(f"{path}: joint {name!r} limits [{lower:g}, {upper:g}] go "
                                 f"beyond {MAX_LIMIT:g} (rad or m); give the joint's real "
                                 "range, or make it continuous")
        steps.append((name, _KINDS[jtype], before, axis, lower, upper))
    return aligned_chain(root.get("name", path.stem), base, tool, steps, np.eye(4), str(path),
                         mimics)
