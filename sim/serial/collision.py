"""Self-collision of a serial robot from its collision geometry, by MuJoCo's contacts.

MuJoCo compiles the robot file (URDF: ``package://`` mesh paths resolved by searching the
file's parent folders for the package; fixed links kept as bodies; visuals dropped) and
reports the contacts at each pose (``mj_kinematics`` + ``mj_collision``). Parent-child
pairs never collide (MuJoCo's default), and neither do pairs already touching at the zero
configuration (coarse convex hulls of neighbouring links, e.g. the Panda's wrist). A
robot file without collision geometry gives no checker.
"""

from __future__ import annotations

import logging
import re
from pathlib import Path

import mujoco
import numpy as np

from sim.serial.spec import SerialChain

log = logging.getLogger(__name__)


def urdf_for_mujoco(path: Path, geometry: bool = True, inertia: bool = False) -> str:
    """The URDF text for MuJoCo: ``package://`` meshes made absolute, compiler options.

    ``geometry=False`` keeps the kinematics only: visuals and collisions dropped and every
    link given a unit inertia (files whose meshes or inertias MuJoCo refuses);
    ``inertia=True`` with it keeps the file's own ``<inertial>`` elements (the masses, for
    gravity torques) and gives links without one a negligible mass.
    """
    text = path.read_text()
    if not geometry and inertia:
        text = re.sub(r"<(visual|collision)\b.*?</\1>", "", text, flags=re.S)
        options = ('<mujoco><compiler fusestatic="false" discardvisual="true" '
                   'strippath="false" boundmass="1e-9" boundinertia="1e-12" '
                   'balanceinertia="true"/></mujoco>')
        return re.sub(r"(<robot[^>]*>)", r"\1" + options, text, count=1)

    def resolve(match: re.Match[str]) -> str:
        package, rest = match.group(1), match.group(2)
        for parent in path.resolve().parents:
            if parent.name == package:
                return str(parent / rest)
            if (parent / package).is_dir():
                return str(parent / package / rest)
        return match.group(0)

    if geometry:
        text = re.sub(r"package:/+([^/\"']+)/([^\"']+)", resolve, text)
    else:
        text = re.sub(r"<(visual|collision|inertial)\b.*?</\1>", "", text, flags=re.S)
        text = re.sub(r"<link([^>]*?)/>", r"<link\1></link>", text)
        text = re.sub(r"(<link[^>]*>)", r'\1<inertial><mass value="1"/><inertia ixx="0.01" '
                      r'iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>', text)
    options = ('<mujoco><compiler fusestatic="false" discardvisual="true" strippath="false"/>'
               "</mujoco>")
    return re.sub(r"(<robot[^>]*>)", r"\1" + options, text, count=1)


class SelfCollision:
    """Which poses of a chain make two non-adjacent links touch.

    Parameters
    ----------
    model : mujoco.MjModel
        The robot with its collision geometry.
    chain : SerialChain
        The chain whose joint values are checked (its joints by name).
    """

    def __init__(self, model: mujoco.MjModel, chain: SerialChain) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        try:
            self.qadr = np.array([model.jnt_qposadr[model.joint(j.name).id]
                                  for j in chain.joints])
        except KeyError as exc:
            raise ValueError(f"joint {exc} of the chain is not in the compiled model") from None
        self.chain = chain
        self.ignored = self._touching(chain.frame_values(np.zeros(chain.n_joints))[0])

    def _touching(self, q: np.ndarray) -> set[tuple[int, int]]:
        m, d = self.model, self.data
        d.qpos[:] = m.qpos0
        d.qpos[self.qadr] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_collision(m, d)
        if d.ncon == 0:
            return set()
        bodies = np.sort(m.geom_bodyid[d.contact.geom[: d.ncon]], axis=1)
        return {(int(a), int(b)) for a, b in bodies}

    def colliding(self, q: np.ndarray) -> np.ndarray:
        """Whether each pose ``(n, J)`` self-collides (bool, ``(n,)``)."""
        values = self.chain.frame_values(q)           # mimic joints follow their masters
        return np.array([bool(self._touching(v) - self.ignored) for v in values], dtype=bool)


def self_collision(path: str | Path, chain: SerialChain) -> SelfCollision | None:
    """A checker for the robot file, or None when it has no usable collision geometry."""
    from sim.mujoco_log import route_mujoco_warnings

    route_mujoco_warnings()
    path = Path(path)
    try:
        if path.suffix.lower() == ".urdf":
            model = mujoco.MjModel.from_xml_string(urdf_for_mujoco(path))
        else:
            model = mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:
        log.warning("self-collision not checked for %s: MuJoCo could not compile it (%s)",
                    path.name, str(exc).splitlines()[0])
        return None
    if model.ngeom == 0:
        log.info("self-collision not checked for %s: no collision geometry", path.name)
        return None
    return SelfCollision(model, chain)


def scene_collision(path: str | Path, chain: SerialChain, scene: str | Path) -> SelfCollision:
    """A checker for the robot in a scene: contacts of its links with each other or the cell.

    ``scene`` is an MJCF of the cell (table, fixtures, walls: geoms in its worldbody, in the
    robot file's root frame, metres). MuJoCo attaches it to the compiled robot; pairs
    touching at the zero configuration (the base standing on the table) are ignored, as
    for self-collision.

    Raises
    ------
    ValueError
        The scene or the robot does not compile, or the scene has no geometry.
    """
    from sim.inputs import MAX_ROBOT_BYTES, input_file
    from sim.mujoco_log import route_mujoco_warnings

    route_mujoco_warnings()
    path, scene = Path(path), input_file(scene, "scene file", MAX_ROBOT_BYTES)
    try:
        robot = (mujoco.MjSpec.from_string(urdf_for_mujoco(path)) if path.suffix.lower()
                 == ".urdf" else mujoco.MjSpec.from_file(str(path)))
        cell = mujoco.MjSpec.from_file(str(scene))
        robot.attach(cell, prefix="scene/", frame=robot.worldbody.add_frame())
        model = robot.compile()
    except ValueError as exc:
        raise ValueError(f"{scene}: MuJoCo could not compile the robot in this scene "
                         f"({str(exc).splitlines()[0]})") from None
    scene_bodies = {0} | {b for b in range(model.nbody)
                          if (mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) or "")
                          .startswith("scene/")}
    if not any(int(model.geom_bodyid[g]) in scene_bodies for g in range(model.ngeom)):
        raise ValueError(f"{scene}: the scene has no geometry to collide with")
    checker = SelfCollision(model, chain)
    welded = {b for b in range(model.nbody) if int(model.body_weldid[b]) == 0}
    # at the zero configuration only the robot's own neighbours and its fixed base on the
    # cell may touch: a moving link inside the scene there is a collision, not a given
    checker.ignored = {(a, b) for a, b in checker.ignored
                       if not ({a, b} & scene_bodies) or {a, b} <= welded}
    return checker
