"""Serial chains from MJCF (or anything MuJoCo compiles), read from the compiled model."""

from __future__ import annotations

import logging
from pathlib import Path

import mujoco
import numpy as np

from sim.inputs import farther_than
from sim.serial.spec import PRISMATIC, REVOLUTE, SerialChain, Step, aligned_chain, transform

log = logging.getLogger(__name__)


def quat_matrix(quat: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) of a MuJoCo quaternion (w, x, y, z)."""
    out = np.zeros(9)
    mujoco.mju_quat2Mat(out, np.asarray(quat, dtype=float))
    return out.reshape(3, 3)


def chain_from_model(model: mujoco.MjModel, base: str, tool: str, source: str = "",
                     ) -> SerialChain:
    """The chain from body ``base`` to body or site ``tool`` of a compiled MuJoCo model.

    Raises
    ------
    ValueError
        Unknown names, ``tool`` not below ``base``, or a ball or free joint on the way.
    """
    obj = mujoco.mjtObj
    base_id = mujoco.mj_name2id(model, obj.mjOBJ_BODY, base)
    if base_id < 0:
        raise ValueError(f"{source}: no body named {base!r} (--base)")
    site_id = mujoco.mj_name2id(model, obj.mjOBJ_SITE, tool)
    body_id = (int(model.site_bodyid[site_id]) if site_id >= 0
               else mujoco.mj_name2id(model, obj.mjOBJ_BODY, tool))
    if body_id < 0:
        raise ValueError(f"{source}: no body or site named {tool!r} (--tool)")
    bodies = []
    b = body_id
    while b != base_id:
        if b == 0:
            raise ValueError(f"{source}: {tool!r} is not below body {base!r}; check --base "
                             "and --tool")
        bodies.append(b)
        b = int(model.body_parentid[b])
    for b in bodies:
        numbers = np.concatenate([model.body_pos[b], model.body_quat[b]])
        if not np.all(np.isfinite(numbers)) or farther_than(model.body_pos[b], 100.0):
            name = mujoco.mj_id2name(model, obj.mjOBJ_BODY, b) or f"body{b}"
            raise ValueError(f"{source}: body {name!r} has position {model.body_pos[b].tolist()}"
                             " (NaN, infinite or more than 100 m from its parent); lengths "
                             "in MJCF are metres")
    steps: list[Step] = []
    for b in reversed(bodies):
        steps.append(("", None, transform(model.body_pos[b], quat_matrix(model.body_quat[b])),
                      np.zeros(3), 0.0, 0.0))
        for j in range(model.body_jntadr[b], model.body_jntadr[b] + model.body_jntnum[b]):
            name = mujoco.mj_id2name(model, obj.mjOBJ_JOINT, j) or f"joint{j}"
            jtype = int(model.jnt_type[j])
            if jtype == mujoco.mjtJoint.mjJNT_HINGE:
                kind = REVOLUTE
            elif jtype == mujoco.mjtJoint.mjJNT_SLIDE:
                kind = PRISMATIC
            else:
                raise ValueError(f"{source}: joint {name!r} is a ball or free joint; serial "
                                 "chains take hinge and slide joints")
            lower, upper = ((float(model.jnt_range[j, 0]), float(model.jnt_range[j, 1]))
                            if model.jnt_limited[j] else (-np.pi, np.pi))
            if not lower < upper or max(abs(lower), abs(upper)) > 1000.0:
                raise ValueError(f"{source}: joint {name!r} range [{lower:g}, {upper:g}] is "
                                 "empty or beyond 1000 (rad or m); give the joint's real "
                                 "range")
            numbers = np.concatenate([model.jnt_pos[j], model.jnt_axis[j]])
            if not np.all(np.isfinite(numbers)) or farther_than(model.jnt_pos[j], 100.0):
                raise ValueError(f"{source}: joint {name!r} has position "
                                 f"{model.jnt_pos[j].tolist()} and axis "
                                 f"{model.jnt_axis[j].tolist()} (NaN, infinite or more than "
                                 "100 m from its body)")
            anchor = transform(model.jnt_pos[j], np.eye(3))
            steps.append((name, kind, anchor, model.jnt_axis[j].copy(), lower, upper))
            steps.append(("", None, transform(-model.jnt_pos[j], np.eye(3)), np.zeros(3),
                          0.0, 0.0))
    tool_transform = (transform(model.site_pos[site_id], quat_matrix(model.site_quat[site_id]))
                      if site_id >= 0 else np.eye(4))
    name = mujoco.mj_id2name(model, obj.mjOBJ_BODY, base_id) or "robot"
    return aligned_chain(Path(source).stem or name, base, tool, steps, tool_transform, source,
                         _joint_couplings(model, {s[0] for s in steps if s[1]}, source))


def _joint_couplings(model: mujoco.MjModel, on_chain: set[str], source: str,
                     ) -> dict[str, tuple[str, float, float]]:
    """Active linear ``<equality><joint>`` constraints between chain joints, as mimics.

    ``joint1 = polycoef[0] + polycoef[1] joint2`` makes ``joint1`` follow ``joint2``; a
    non-linear polynomial, or a master off the chain, leaves the joint independent (a
    warning).
    """
    obj = mujoco.mjtObj
    mimics: dict[str, tuple[str, float, float]] = {}
    for e in range(model.neq):
        if model.eq_type[e] != mujoco.mjtEq.mjEQ_JOINT or not model.eq_active0[e]:
            continue
        follower = mujoco.mj_id2name(model, obj.mjOBJ_JOINT, int(model.eq_obj1id[e])) or ""
        if follower not in on_chain or model.eq_obj2id[e] < 0:
            continue
        master = mujoco.mj_id2name(model, obj.mjOBJ_JOINT, int(model.eq_obj2id[e])) or ""
        coef = model.eq_data[e, :5]
        if master not in on_chain or np.any(coef[2:] != 0) or not np.all(np.isfinite(coef)):
            log.warning("%s: joint %r is coupled to %r by a constraint this harness does not "
                        "follow (master off the chain, or not linear); here it is an "
                        "independent joint with its own reading", Path(source).name,
                        follower, master)
            continue
        mimics[follower] = (master, float(coef[1]), float(coef[0]))
    return mimics


def load_mjcf(path: str | Path, base: str, tool: str) -> SerialChain:
    """The chain from body ``base`` to body or site ``tool`` of an MJCF file."""
    from sim.mujoco_log import route_mujoco_warnings

    route_mujoco_warnings()
    try:
        model = mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:
        raise ValueError(f"{path}: MuJoCo could not compile it ({str(exc).splitlines()[0]})"
                         ) from None
    return chain_from_model(model, base, tool, str(path))
