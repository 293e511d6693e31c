"""Serial chains from URDF: the kinematic tags only (meshes are not needed or read)."""

from __future__ import annotations

import logging
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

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

_KINDS = {"revolute": REVOLUTE, "continuous": REVOLUTE, "prismatic": PRISMATIC, "fixed": None}


def _vector(element: ET.Element | None, attribute: str, default: str) -> np.ndarray:
    text = default if element is None else element.get(attribute, default)
    try:
        values = np.array([float(v) for v in text.split()])
    except ValueError:
        raise ValueError(f"URDF {attribute}={text!r} is not three numbers") from None
    if values.shape != (3,) or not np.all(np.isfinite(values)):
        raise ValueError(f"URDF {attribute}={text!r} is not three finite numbers")
    return values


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
            by_child[child.get("link")] = element
    path_joints: list[ET.Element] = []
    link: str | None = tool
    while link != base:
        found = by_child.get(link)
        if found is None:
            raise ValueError(f"{path}: link {tool!r} does not descend from {base!r} (reached "
                             f"the root at {link!r}); check --base and --tool")
        path_joints.append(found)
        parent = found.find("parent")
        link = parent.get("link") if parent is not None else None
    steps: list[Step] = []
    for joint in reversed(path_joints):
        name, jtype = joint.get("name", "?"), joint.get("type", "")
        if jtype not in _KINDS:
            raise ValueError(f"{path}: joint {name!r} has type {jtype!r}; serial chains take "
                             "revolute, continuous, prismatic or fixed joints")
        mimic = joint.find("mimic")
        if mimic is not None and _KINDS[jtype] is not None:
            log.warning("%s: joint %r mimics %r; here it is an independent joint with its own "
                        "reading (choose a tool frame before it for the arm alone)", path.name,
                        name, mimic.get("joint"))
        origin = joint.find("origin")
        before = transform(_vector(origin, "xyz", "0 0 0"),
                           rpy_matrix(_vector(origin, "rpy", "0 0 0")))
        axis = _vector(joint.find("axis"), "xyz", "1 0 0")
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
                lower, upper = float(limit.get("lower", "0")), float(limit.get("upper", "0"))
            if not lower < upper:
                raise ValueError(f"{path}: joint {name!r} limits [{lower}, {upper}] are empty")
        steps.append((name, _KINDS[jtype], before, axis, lower, upper))
    return aligned_chain(root.get("name", path.stem), base, tool, steps, np.eye(4), str(path))
