"""MJCF of the platform, generated from a :class:`~sim.truth.TrueRobot`.

The body frames come from the same elementary transforms as the analytic model, evaluated
at zero physical joint angles, so that MuJoCo and :func:`sim.truth.true_tool_poses` agree to
rounding. MuJoCo works in metres (so gravity and masses are physical); the rest of the
harness in millimetres. The MuJoCo world frame is the true robot's base frame ``W`` (z up).

``models/platform.xml`` and ``models/scene.xml`` are this generator's output at nominal
geometry (``python -m study render`` and the tests regenerate and compare them).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from sim.kinematics import FIRST_JOINT_OP, JOINT_RANGES, R_BASE_FRAME0, chain_frames
from sim.truth import TrueRobot
from sim.units import M_PER_MM

MODELS_DIR = Path(__file__).resolve().parent.parent / "models"

#: Encoder joints and the passive ones, in qpos order of the generated model.
ENCODER_JOINT_NAMES = ("J1", "J2", "J4", "J5")
MARKER_SITES = ("marker1", "marker2", "marker3")
#: Wire anchors on the fixed frame (W, mm) and on the platform (J5 body frame, mm).
FRAME_CORNERS = np.array([[x, y, z] for x in (-450.0, 1150.0) for y in (-650.0, 650.0)
                          for z in (-150.0, 1250.0)])
PLATFORM_ANCHORS = np.array([[60.0, -40.0, 40.0], [60.0, 40.0, 40.0], [60.0, -40.0, -40.0],
                             [60.0, 40.0, -40.0]])
#: Wire i runs from FRAME_CORNERS[i] to PLATFORM_ANCHORS[WIRE_PLATFORM[i]].
WIRE_PLATFORM = (2, 0, 3, 1, 2, 0, 3, 1)

#: Masses (kg) of the moving bodies.
MASSES = {"link1": 0.8, "bar1": 0.35, "bar2": 0.35, "coupler": 0.4, "link4": 0.9,
          "platform": 1.2}


@dataclass(frozen=True)
class ModelOptions:
    """Physical options of the generated model.

    Attributes
    ----------
    timestep : float
        Integration step (s).
    servo_kp : float
        Position-servo stiffness of the encoder joints (N m / rad).
    servo_kv : float
        Servo damping (N m s / rad).
    joint_damping : float
        Passive joint damping (N m s / rad), all hinges.
    """

    timestep: float = 0.002
    servo_kp: float = 3000.0
    servo_kv: float = 80.0
    joint_damping: float = 2.0


def _fmt(values: np.ndarray | list[float]) -> str:
    return " ".join(f"{float(v):.17g}" for v in np.ravel(values))


def _quat(R: np.ndarray) -> str:
    x, y, z, w = Rotation.from_matrix(R).as_quat()
    return _fmt([w, x, y, z])


def _joint_groups(ops: tuple) -> dict[str, tuple[int, int]]:
    """First and last op index of each joint's group of elementary transforms."""
    groups: dict[str, tuple[int, int]] = {}
    names = {0: "J1", 1: "J2", 2: "J4", 3: "J5"}
    for i, op in enumerate(ops):
        if not op.joints:
            continue
        name = "J3" if any(j == 4 for j, _ in op.joints) else names[op.joints[0][0]]
        tilted = i > 0 and ops[i - 1].kind == 2 and i + 2 < len(ops) and ops[i + 1].kind == 2
        groups[name] = (i - 1, i + 2) if tilted and name in ("J1", "J4") else (i, i)
    return groups


def body_frames(truth: TrueRobot) -> dict[str, np.ndarray]:
    """Frames (4x4, tracker frame, mm) at zero physical joint angles, and hinge axes.

    Returns a dict with the body frames ``link1, bar1, coupler, link4, platform``, the
    frames ``frame0``, ``frame1`` (before J2), ``J3`` (the J3 point before the coupler
    rotation), ``tool`` (marker body) and the hinge axes ``axis_J1`` .. ``axis_J5`` in their
    body's coordinates. The last robot's frames are kept (building a mechanism asks twice);
    the arrays are read-only.
    """
    if _LAST_FRAMES and _LAST_FRAMES[0] is truth:
        return dict(_LAST_FRAMES[1])
    frames = _body_frames(truth)
    for value in frames.values():
        value.setflags(write=False)
    _LAST_FRAMES[:] = [truth, frames]
    return dict(frames)


_LAST_FRAMES: list = []


def _body_frames(truth: TrueRobot) -> dict[str, np.ndarray]:
    ops = truth.ops()
    q = np.concatenate([-truth.offsets, [0.0]])[None]
    frames = [f[0] for f in chain_frames(q, truth.params.vector, ops=ops)]
    groups = _joint_groups(ops)
    out: dict[str, np.ndarray] = {"frame0": frames[FIRST_JOINT_OP], "tool": frames[-1]}
    for body, joint in (("link1", "J1"), ("bar1", "J2"), ("coupler", "J3"), ("link4", "J4"),
                        ("platform", "J5")):
        first, last = groups[joint]
        out[body] = frames[last + 1]
        if first == last:
            axis_before = np.array([0.0, 0.0, 1.0])
        else:
            axis_before = ops[first].matrix[:3, :3] @ np.array([0.0, 0.0, 1.0])
        # the axis is given in the frame before the group; express it in the body frame
        rel = np.linalg.inv(frames[last + 1]) @ frames[first]
        out[f"axis_{joint}"] = rel[:3, :3] @ axis_before
    out["frame1"] = frames[groups["J2"][0]]
    out["J3"] = frames[groups["J3"][0]]
    return out


def _relative(parent: np.ndarray, child: np.ndarray) -> np.ndarray:
    return np.linalg.inv(parent) @ child


def platform_xml(truth: TrueRobot | None = None, options: ModelOptions | None = None) -> str:
    """The mechanism as an MJCF document (a string)."""
    truth = truth or TrueRobot()
    opt = options or ModelOptions()
    f = body_frames(truth)
    world = f["frame0"] @ np.block([[R_BASE_FRAME0[:3, :3].T, np.zeros((3, 1))],
                                    [np.zeros((1, 3)), np.ones((1, 1))]])

    def placement(parent: np.ndarray, child: np.ndarray) -> str:
        rel = _relative(parent, child)
        return f'pos="{_fmt(rel[:3, 3] * M_PER_MM)}" quat="{_quat(rel[:3, :3])}"'

    def point_in(frame: np.ndarray, point_tracker: np.ndarray) -> np.ndarray:
        return (np.linalg.inv(frame) @ np.append(point_tracker, 1.0))[:3]

    def capsule(name: str, start: np.ndarray, end: np.ndarray, mass: float,
                radius: float = 12.0, rgba: str = "0.55 0.6 0.7 1") -> str:
        return (f'<geom name="{name}" type="capsule" fromto="{_fmt(start * M_PER_MM)} '
                f'{_fmt(end * M_PER_MM)}" size="{radius * M_PER_MM:.6g}" mass="{mass}" '
                f'rgba="{rgba}"/>')

    ranges = np.degrees(JOINT_RANGES)
    limit = {"J1": ranges[0], "J2": ranges[1], "J4": ranges[2], "J5": ranges[3]}

    def hinge(name: str, axis: np.ndarray) -> str:
        rng = limit.get(name)
        lim = f' range="{rng[0] - 5:g} {rng[1] + 5:g}"' if rng is not None else ""
        return (f'<joint name="{name}" type="hinge" axis="{_fmt(axis)}" '
                f'damping="{opt.joint_damping}"{lim}/>')

    link1, bar1, coupler, link4, platform = (f[b] for b in ("link1", "bar1", "coupler",
                                                             "link4", "platform"))
    frame1 = f["frame1"]
    spacing = truth.pivot_spacing
    bar2_frame = frame1 @ np.array([[1, 0, 0, 0], [0, 1, 0, -spacing], [0, 0, 1, 0],
                                    [0, 0, 0, 1.0]])
    bar2_length = truth.params["a2"] + truth.bar2_delta
    j3b_tracker = f["J3"][:3, 3] + frame1[:3, :3] @ np.array([0.0, -spacing, 0.0])
    j3b_in_coupler = point_in(coupler, j3b_tracker)
    j2_in_link1 = point_in(link1, frame1[:3, 3])
    j3_in_bar1 = point_in(bar1, f["J3"][:3, 3])
    j4_in_coupler = point_in(coupler, link4[:3, 3])
    j5_in_link4 = point_in(link4, platform[:3, 3])
    tool = f["tool"]
    markers = [point_in(platform, (tool @ np.append(m, 1.0))[:3]) for m in truth.markers]
    tool_origin = point_in(platform, tool[:3, 3])
    zero = np.zeros(3)

    wires_sites = "\n".join(
        f'      <site name="anchor{i + 1}" pos="{_fmt(c * M_PER_MM)}" size="0.012" '
        f'rgba="0.9 0.7 0.1 1"/>' for i, c in enumerate(FRAME_CORNERS))
    platform_sites = "\n".join(
        f'            <site name="wire_attach{i + 1}" pos="{_fmt(a * M_PER_MM)}" size="0.006"/>'
        for i, a in enumerate(PLATFORM_ANCHORS))
    marker_sites = "\n".join(
        f'            <site name="{name}" pos="{_fmt(m * M_PER_MM)}" size="0.0055" '
        f'rgba="0.95 0.95 0.95 1"/>' for name, m in zip(MARKER_SITES, markers, strict=True))
    tendons = "\n".join(
        f'    <spatial name="wire{i + 1}" width="0.0015" rgba="0.2 0.2 0.2 1">'
        f'<site site="anchor{i + 1}"/><site site="wire_attach{WIRE_PLATFORM[i] + 1}"/>'
        f'</spatial>' for i in range(len(FRAME_CORNERS)))
    wire_actuators = "\n".join(
        f'    <motor name="wire{i + 1}_tension" tendon="wire{i + 1}" forcerange="-400 0" '
        f'ctrlrange="-400 0"/>' for i in range(len(FRAME_CORNERS)))
    wire_sensors = "\n".join(f'    <tendonpos name="wire{i + 1}_length" tendon="wire{i + 1}"/>'
                             for i in range(len(FRAME_CORNERS)))
    servos = "\n".join(
        f'    <position name="{j}_servo" joint="{j}" kp="{opt.servo_kp}" kv="{opt.servo_kv}"/>'
        for j in ENCODER_JOINT_NAMES)
    return f"""<mujoco model="wire_platform_4dof">
  <!-- Generated by sim/mjcf.py from the parameter object; lengths in metres here,
       millimetres everywhere else in the harness. World frame = robot base frame W
       (z up, y = pitch axis). -->
  <compiler angle="degree" autolimits="true"/>
  <option timestep="{opt.timestep}" integrator="discrete" gravity="0 0 -9.81"/>
  <default>
    <geom contype="0" conaffinity="0"/>
  </default>
  <worldbody>
    <body name="tracker" {placement(world, np.eye(4))}>
      <camera name="tracker_camera" fovy="50"/>
      <geom name="tracker_housing" type="box" size="0.2 0.03 0.04" rgba="0.1 0.1 0.1 1"/>
    </body>
    <body name="base" {placement(world, f["frame0"])}>
      <geom name="base_pedestal" type="cylinder" size="0.05 0.04" rgba="0.3 0.3 0.35 1"/>
      <body name="link1" {placement(f["frame0"], link1)}>
        {hinge("J1", f["axis_J1"])}
        {capsule("link1_geom", zero, j2_in_link1, MASSES["link1"])}
        <body name="bar1" {placement(link1, bar1)}>
          {hinge("J2", f["axis_J2"])}
          {capsule("bar1_geom", zero, j3_in_bar1, MASSES["bar1"], 8.0)}
          <body name="coupler" {placement(bar1, coupler)}>
            {hinge("J3", f["axis_J3"])}
            {capsule("coupler_geom", j3b_in_coupler, j4_in_coupler, MASSES["coupler"], 9.0)}
            <!-- J3b: where the second bar meets the coupler (loop closure, see equality) -->
            <site name="coupler_j3b" pos="{_fmt(j3b_in_coupler * M_PER_MM)}" size="0.004"/>
            <body name="link4" {placement(coupler, link4)}>
              {hinge("J4", f["axis_J4"])}
              {capsule("link4_geom", zero, j5_in_link4, MASSES["link4"], 11.0)}
              <body name="platform" {placement(link4, platform)}>
                {hinge("J5", f["axis_J5"])}
                {capsule("platform_geom", zero, tool_origin, MASSES["platform"], 14.0,
                         "0.8 0.3 0.2 1")}
                <site name="tool_frame" pos="{_fmt(tool_origin * M_PER_MM)}" size="0.003"/>
{marker_sites}
{platform_sites}
              </body>
            </body>
          </body>
        </body>
        <body name="bar2" {placement(link1, bar2_frame)}>
          <joint name="J2b" type="hinge" axis="0 0 1" damping="{opt.joint_damping}"/>
          {capsule("bar2_geom", zero, np.array([bar2_length, 0.0, 0.0]), MASSES["bar2"], 8.0)}
          <site name="bar2_tip" pos="{_fmt(np.array([bar2_length, 0.0, 0.0]) * M_PER_MM)}"
                size="0.004"/>
        </body>
      </body>
    </body>
{wires_sites}
  </worldbody>
  <equality>
    <!-- The parallelogram's loop is closed here: the tip of the second bar (J2b -> J3b) is
         held on the coupler's J3b site. Site-based so that a bar-length error shows up as
         a rotated coupler instead of being hidden by an anchor computed at qpos0. Stiff
         solref/solimp keep the loop closed to ~1e-5 mm under gravity. -->
    <connect name="parallelogram_loop" site1="bar2_tip" site2="coupler_j3b"
             solref="1e-4 1" solimp="0.99 0.9999 0.001 0.5 2"/>
  </equality>
  <tendon>
{tendons}
  </tendon>
  <actuator>
{servos}
{wire_actuators}
  </actuator>
  <sensor>
{chr(10).join(f'    <jointpos name="{j}_angle" joint="{j}"/>' for j in ENCODER_JOINT_NAMES)}
    <jointpos name="J3_angle" joint="J3"/>
{chr(10).join(f'    <framepos name="{m}_pos" objtype="site" objname="{m}"/>' for m in MARKER_SITES)}
{wire_sensors}
  </sensor>
</mujoco>
"""


def scene_xml() -> str:
    """Scene wrapper that includes ``platform.xml`` (floor, light, a view camera)."""
    return """<mujoco model="wire_platform_scene">
  <!-- Scene around the platform: floor, light and a view camera. -->
  <include file="platform.xml"/>
  <visual>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.6 0.6 0.6"/>
    <global offwidth="960" offheight="720"/>
  </visual>
  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.78 0.84 0.9"
             rgb2="0.36 0.42 0.5" width="256" height="1536"/>
    <texture name="grid" type="2d" builtin="checker" width="256" height="256"
             rgb1="0.82 0.84 0.86" rgb2="0.72 0.74 0.76"/>
    <material name="floor_material" texture="grid" texrepeat="6 6"/>
  </asset>
  <worldbody>
    <light name="key_light" pos="0.5 -1.5 2.5" dir="-0.2 0.6 -1"/>
    <geom name="floor" type="plane" size="2 2 0.01" pos="0 0 -0.2" material="floor_material"/>
    <camera name="overview" pos="1.3 -1.3 1.1" xyaxes="0.79 0.61 0 -0.209 0.271 0.935"/>
  </worldbody>
</mujoco>
"""


def write_model_files(directory: Path = MODELS_DIR) -> tuple[Path, Path]:
    """Write ``platform.xml`` (nominal geometry) and ``scene.xml`` into ``directory``."""
    directory.mkdir(parents=True, exist_ok=True)
    platform, scene = directory / "platform.xml", directory / "scene.xml"
    platform.write_text(platform_xml())
    scene.write_text(scene_xml())
    return platform, scene


def build_model(truth: TrueRobot | None = None, options: ModelOptions | None = None,
                scene: bool = False) -> mujoco.MjModel:
    """Compile the MuJoCo model of a true robot (``scene=True`` adds floor, light, camera)."""
    xml = platform_xml(truth, options)
    if not scene:
        return mujoco.MjModel.from_xml_string(xml)
    return mujoco.MjModel.from_xml_string(scene_xml(), {"platform.xml": xml.encode()})
