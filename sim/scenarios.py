"""Named error budgets: what differs between the true robot and the nominal one, and how.

Each scenario draws a :class:`~sim.truth.TrueRobot` from a seeded Generator and says how it
is measured (placement, encoders, tracker). ``noise_scale`` (see :func:`sim.simulate`)
scales every *random measurement* error (tracker noise and outliers, encoder resolution and
backlash); it does not change the true robot.

- ``clean``: only the parameters of the ``paper18`` model differ from nominal, placement is
  exact, the tool definition is right; tracker noise only. The calibration model is exact,
  so identified parameters can be compared with the truth and their reported standard
  deviations checked.
- ``paper``: the sources a real prototype has, and only those. The wires hold the platform
  against gravity (feed-forward tensions, servos correct the rest) and the encoders sit on
  the joints, so a deflection of the actuation that moves a joint is read by its encoder and
  is not an error. What the encoders cannot see is (each magnitude's reason is beside it in
  ``SCENARIOS``): encoder offsets, link-length and twist tolerances, the J1/J4 axis
  misalignments the 18-parameter model ignores, a second parallelogram bar off by
  a machining tolerance, encoder eccentricity, backlash and resolution on the joint side,
  bearing clearance whose side and size follow each pose's static load (gravity plus the
  wire tensions; :mod:`sim.clearance`, deterministic for a given robot), marker-definition
  errors, tracker noise with outliers. Every magnitude comes from a physical reason written
  beside it (a tolerance class, bearing data, the assembly method), none from the paper's
  tables: the paper's Table 8 is compared with a population of such robots, not targeted.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from sim.encoders import EncoderModel
from sim.mjcf import ModelOptions
from sim.parameters import DEG, MODELS, Parameters
from sim.tracker import TrackerModel
from sim.truth import CLEARANCE_TRANSITION_NM, TrueRobot


@dataclass(frozen=True)
class Scenario:
    """An error budget (standard deviations of zero-mean Gaussian draws).

    Attributes
    ----------
    name, description : str
    perturbed : tuple of str
        Chain parameters that differ from nominal.
    offset_std_deg : float
        Encoder offsets.
    length_std_mm : float
        Link lengths and translation parameters.
    angle_std_deg : float
        Twist/tilt angle parameters and base/tool rotations.
    misalignment_std_deg : float
        The four J1/J4 misalignment parameters (if perturbed).
    axis_tilt_std_deg : float
        J1 and J4 axis tilts (outside ``paper18``; the ``full`` model's misalignment
        parameters absorb them exactly).
    bar2_delta_std_mm : float
        Second-bar length mismatch.
    marker_error_std_mm : float
        Marker-definition errors: size of the errors' non-rigid part, i.e. the fit error
        they alone cause (mm). Drawn in a random direction and scaled to exactly this, so
        the tracker's fit-error floor does not change from seed to seed.
    clearance_deg : float
        Bearing clearance of the serial joints J1-J5: the largest tilt of each joint's
        distal part perpendicular to its axis (deg). In each pose the tilt's side and size
        follow from the joint's static load (:mod:`sim.clearance`): a deterministic
        property of the robot, not measurement noise, so ``noise_scale`` does not scale it
        and the true-accuracy grid contains it.
    clearance_transition_nm : float
        Bending moment at which the clearance is mostly taken up (N m).
    compliant : bool
        Wire- and servo-held placement, settled under gravity (else exact).
    model_options : ModelOptions
        Servo gains of the compliant placement.
    encoder : EncoderModel
    tracker : TrackerModel
    fixed_magnitude : bool
        Scale each group's draw (offsets, misalignments, axis tilts) so its RMS equals the
        stated std exactly: random directions, fixed size, so every seed's robot is about as
        wrong as the budget says (a fair Monte-Carlo over directions, not over luck).
    """

    name: str
    description: str
    perturbed: tuple[str, ...]
    offset_std_deg: float = 1.0
    length_std_mm: float = 2.0
    angle_std_deg: float = 0.5
    misalignment_std_deg: float = 0.0
    axis_tilt_std_deg: float = 0.0
    bar2_delta_std_mm: float = 0.0
    marker_error_std_mm: float = 0.0
    clearance_deg: float = 0.0
    clearance_transition_nm: float = CLEARANCE_TRANSITION_NM
    compliant: bool = False
    model_options: ModelOptions = field(default_factory=ModelOptions)
    encoder: EncoderModel = field(default_factory=lambda: EncoderModel(resolution_deg=0.0))
    tracker: TrackerModel = field(default_factory=TrackerModel)
    fixed_magnitude: bool = False

    def sample_truth(self, rng: np.random.Generator) -> TrueRobot:
        """Draw a true robot.

        Parameters
        ----------
        rng : numpy.random.Generator
            The only source of randomness; the draw order is fixed.

        Returns
        -------
        TrueRobot
        """
        values, groups, std = _draw_plan(self)
        values = values.copy()
        draws = rng.standard_normal(len(values))
        if self.fixed_magnitude:
            for chosen in groups:
                if chosen.size:
                    draws[chosen] /= np.sqrt(np.mean(draws[chosen] ** 2))
        perturbed = std > 0
        values[perturbed] += std[perturbed] * draws[perturbed]
        tilt = rng.standard_normal(4)
        if self.fixed_magnitude:
            tilt /= np.sqrt(np.mean(tilt**2))
        tilt *= self.axis_tilt_std_deg * DEG
        bar2 = float(rng.standard_normal() * self.bar2_delta_std_mm)
        markers = _marker_errors(rng.standard_normal((3, 3)), self.marker_error_std_mm)
        return TrueRobot(Parameters(values), (float(tilt[0]), float(tilt[1])),
                         (float(tilt[2]), float(tilt[3])), bar2, markers,
                         clearance=float(np.radians(self.clearance_deg)),
                         clearance_transition=self.clearance_transition_nm)

    def summary(self) -> dict:
        """The budget as a JSON-ready dict (for truth.json and reports)."""
        return {
            "name": self.name, "perturbed": list(self.perturbed),
            "offset_std_deg": self.offset_std_deg, "length_std_mm": self.length_std_mm,
            "angle_std_deg": self.angle_std_deg,
            "misalignment_std_deg": self.misalignment_std_deg,
            "axis_tilt_std_deg": self.axis_tilt_std_deg,
            "bar2_delta_std_mm": self.bar2_delta_std_mm,
            "marker_error_std_mm": self.marker_error_std_mm,
            "clearance_deg": self.clearance_deg,
            "clearance_transition_nm": self.clearance_transition_nm,
            "compliant": self.compliant,
            "fixed_magnitude": self.fixed_magnitude,
            "servo_kp": self.model_options.servo_kp,
            "model_options": asdict(self.model_options),
            "encoder_resolution_deg": self.encoder.resolution_deg,
            "encoder_backlash_deg": self.encoder.backlash_deg,
            "encoder_eccentricity_deg": self.encoder.eccentricity_deg,
            "tracker": {k: getattr(self.tracker, k) for k in self.tracker.__dataclass_fields__},
        }


def _draw_plan(scenario: Scenario) -> tuple[np.ndarray, tuple[np.ndarray, ...], np.ndarray]:
    """Nominal vector, the fixed-magnitude groups and each parameter's std, per scenario.

    ``std`` is 0 for parameters the scenario leaves at nominal (a perturbed parameter with
    a zero std stays nominal either way). Kept per scenario object (hashing the nested
    dataclass costs more than the draw).
    """
    hit = _PLANS.get(id(scenario))
    if hit is not None and hit[0] is scenario:
        return hit[1]
    plan = _new_draw_plan(scenario)
    if len(_PLANS) > 64:
        _PLANS.clear()
    _PLANS[id(scenario)] = (scenario, plan)
    return plan


_PLANS: dict[int, tuple[Scenario, tuple[np.ndarray, tuple[np.ndarray, ...], np.ndarray]]] = {}


def _new_draw_plan(scenario: Scenario) -> tuple[np.ndarray, tuple[np.ndarray, ...], np.ndarray]:
    values = Parameters.nominal().vector.copy()
    misaligned = set(MODELS["full"].parameter_names) - set(MODELS["paper18"].parameter_names)
    specs = Parameters.nominal_specs()
    offset = [i for i, sp in enumerate(specs) if sp.name.startswith("offset")]
    tilted = [i for i, sp in enumerate(specs) if sp.name in misaligned]
    groups = tuple(np.array([i for i in idx if specs[i].name in scenario.perturbed], dtype=int)
                   for idx in (offset, tilted))
    std = np.zeros(len(values))
    for i, spec in enumerate(specs):
        if spec.name not in scenario.perturbed:
            continue
        if i in offset:
            std[i] = scenario.offset_std_deg * DEG
        elif i in tilted:
            std[i] = scenario.misalignment_std_deg * DEG
        elif spec.kind == "length":
            std[i] = scenario.length_std_mm
        else:
            std[i] = scenario.angle_std_deg * DEG
    return values, groups, std


def _marker_errors(direction: np.ndarray, fit_floor_mm: float) -> np.ndarray:
    """A purely non-rigid marker error pattern (3, 3) whose rigid-fit residual is the floor.

    The random pattern is made small (1 mm), its best rigid motion is removed (a rigid part
    would only move the tool frame, which calibration absorbs), and the rest is scaled to
    the floor. Without the removal a nearly rigid draw would be blown up to centimetres.
    """
    from sim.tracker import rigid_fit
    from sim.truth import TOOL_DEFINITION

    if fit_floor_mm == 0:
        return np.zeros((3, 3))
    moved = TOOL_DEFINITION + direction / np.sqrt(np.mean(direction**2))
    pose, _ = rigid_fit(TOOL_DEFINITION, moved[None])
    fitted = TOOL_DEFINITION @ pose[0, :3, :3].T + pose[0, :3, 3]
    pattern = moved - fitted                          # non-rigid part, in the world frame
    pattern = pattern @ pose[0, :3, :3]               # back into the body frame
    rms = np.sqrt(np.mean(np.sum(pattern**2, axis=1)))
    return pattern * fit_floor_mm / rms


SCENARIOS: dict[str, Scenario] = {
    "clean": Scenario(
        "clean", "calibration model exact (paper18 parameters perturbed), exact placement, "
        "tracker noise only (Gaussian, no outliers)", MODELS["paper18"].parameter_names,
        tracker=TrackerModel(outlier_probability=0.0)),
    "paper": Scenario(
        "paper", "the prototype's error sources (encoders on the joints, gravity held by the "
        "wires, load-driven bearing clearance), each magnitude from a physical reason",
        MODELS["full"].parameter_names,
        # Every magnitude below comes from a reason written before any comparison with the
        # paper; a tolerance quoted as +-L is taken as two standard deviations (L / 2).
        # Relative encoders zeroed by eye at power-up, no fixture: a link set within about
        # +-2 deg of its mark (+-10 mm at a 300 mm link end).
        offset_std_deg=1.0,
        # Saw-cut link tubes and joint blocks bolted through clearance holes: each joint
        # centre within +-3 mm of the drawing.
        length_std_mm=1.5,
        # Twists between nominally perpendicular/parallel axes of machined plates, ISO
        # 2768-K general tolerance: perpendicularity 0.4 mm over 100 mm = +-0.23 deg.
        angle_std_deg=0.11,
        # J1/J4 housings bolted on by hand without dowels: M5 bolts in 5.5 mm holes (ISO 273
        # medium) let a housing turn +-0.5 mm over its 50 mm bolt spacing = +-0.57 deg. In
        # the full model, not in paper18 (the paper's model assumes zero).
        misalignment_std_deg=0.3,
        # J1/J4 axis tilts: none drawn. The full model's misalignment parameters absorb a
        # tilt exactly (noise-free fit residual 3e-13 mm), and its cause is the same housing
        # fit as the misalignments', which would count it twice.
        axis_tilt_std_deg=0.0,
        # Second parallelogram bar, ISO 2768-m on 400 mm: +-0.5 mm (coupler turns by about
        # 0.2 deg over the 80 mm pivot spacing per 0.25 mm).
        bar2_delta_std_mm=0.25,
        # Non-rigid marker-definition error: marker posts on a hand-built body whose
        # definition was digitised with the tracker itself (0.25 mm RMS per marker for a
        # Polaris-class camera, the random part averaged away over many frames).
        marker_error_std_mm=0.15,
        # Bearing clearance of J1-J5: 0.05 mm radial play (H7/g6 housing fit plus C3
        # internal clearance of a 10 mm bore bearing) over an 11 mm bearing pair tilts a
        # link by up to 0.25 deg; side and size from each pose's static load.
        clearance_deg=0.25,
        compliant=True,
        # servo stiffness of the position loop that corrects what the wires leave
        model_options=ModelOptions(servo_kp=700.0),
        # joint-side encoders: set-screw coupling play 0.1 deg, disc eccentricity 0.02 mm
        # on a 30 mm radius (0.04 deg), 20,000 counts per revolution
        encoder=EncoderModel(backlash_deg=0.1, eccentricity_deg=0.04),
        # robots built to these tolerances differ in how wrong each is: magnitudes drawn,
        # not fixed
        fixed_magnitude=False),
}


def get_scenario(name: str) -> Scenario:
    """Scenario by name, or a one-line error listing the known ones."""
    try:
        return SCENARIOS[name]
    except KeyError:
        raise ValueError(f"unknown scenario {name!r}; choose one of {sorted(SCENARIOS)}") \
            from None
