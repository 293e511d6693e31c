"""Kinematic parameters of the 4-DOF linkage: one typed object, vector round-trip, bounds.

Internal units are **millimetres and radians** everywhere in the library; degrees appear only
at the boundaries (data files, reports, ``Parameters.to_display``).

The *chain* is the over-parameterised serial model of the linkage (27 parameters, see
``models/README.md`` for frames and conventions). A *calibration model* (``paper18``,
``full``) is a subset of the chain that is identified; the parameters outside it stay at
their nominal (or given) value.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

Kind = Literal["length", "angle"]

DEG = np.pi / 180.0


@dataclass(frozen=True)
class ParameterSpec:
    """One kinematic parameter of the chain.

    Attributes
    ----------
    name : str
        Identifier used in files, tables and the CLI.
    kind : {"length", "angle"}
        Lengths are stored in mm, angles in rad; angles are displayed in degrees.
    nominal : float
        Nominal (design) value in internal units (mm or rad).
    half_range : float
        Bounds are ``nominal +- half_range`` (internal units).
    expected_deviation : float
        Typical manufacturing/assembly deviation (internal units), used for the
        ``expected`` column scaling and for seeded random perturbations.
    group : str
        Which part of the mechanism the parameter belongs to.
    description : str
        What the parameter means geometrically.

    """

    name: str
    kind: Kind
    nominal: float
    half_range: float
    expected_deviation: float
    group: str
    description: str

    @property
    def unit(self) -> str:
        """Display unit: ``"mm"`` for lengths, ``"deg"`` for angles."""
        return "mm" if self.kind == "length" else "deg"

    @property
    def display_factor(self) -> float:
        """Multiply an internal value by this to get display units (mm or deg)."""
        return 1.0 if self.kind == "length" else 1.0 / DEG


def _length(name: str, nominal: float, group: str, description: str, half_range: float = 50.0,
            deviation: float = 1.0) -> ParameterSpec:
    return ParameterSpec(name, "length", float(nominal), half_range, deviation, group, description)


def _angle(name: str, nominal_deg: float, group: str, description: str,
           half_range_deg: float = 15.0, deviation_deg: float = 0.5) -> ParameterSpec:
    return ParameterSpec(name, "angle", nominal_deg * DEG, half_range_deg * DEG,
                         deviation_deg * DEG, group, description)


#: The over-parameterised chain, in chain order (tracker -> base -> J1 ... J5 -> tool).
CHAIN: tuple[ParameterSpec, ...] = (
    _length("base_x", 0.0, "base", "robot base origin in the tracker frame, x", 300.0, 5.0),
    _length("base_y", -500.0, "base", "robot base origin in the tracker frame, y", 300.0, 5.0),
    _length("base_z", -1500.0, "base", "robot base origin in the tracker frame, z", 300.0, 5.0),
    _angle("base_rx", 0.0, "base", "base rotation about frame-0 x (after nominal orientation)",
           30.0, 1.0),
    _angle("base_ry", 0.0, "base", "base rotation about frame-0 y", 30.0, 1.0),
    _angle("base_rz", 0.0, "base", "base rotation about frame-0 z (= J1 axis)", 30.0, 1.0),
    _angle("offset1", 0.0, "J1", "J1 encoder offset (DH theta of J1 = q1 + offset1 - 90 deg)",
           15.0, 1.0),
    _length("d1", 0.0, "J1-J2 (DH)", "DH offset along J1 axis to the J1-J2 common normal"),
    _length("a1", 100.0, "J1-J2 (DH)", "DH length of link 1 (J1 axis to J2 axis)"),
    _angle("alpha1", -90.0, "J1-J2 (DH)", "DH twist from J1 axis to J2 axis"),
    _angle("offset2", 0.0, "J2", "J2 encoder offset (input bar of the parallelogram)", 15.0, 1.0),
    _length("a2", 400.0, "J2-J3 (Hayati)", "parallelogram bar length (J2 axis to J3 axis)"),
    _angle("theta3", 0.0, "J3-J4 (DH)", "DH theta of the coupler (J3 angle at q2 = 0)"),
    _length("d3", 0.0, "J3-J4 (DH)", "DH offset along J3 axis to the J3-J4 common normal"),
    _length("a3", 60.0, "J3-J4 (DH)", "DH length of the coupler offset (J3 axis to J4 axis)"),
    _angle("alpha3", 90.0, "J3-J4 (DH)", "DH twist from J3 axis to J4 axis"),
    _angle("offset4", 0.0, "J4", "J4 encoder offset (DH theta of J4 = q4 + offset4 + 90 deg)",
           15.0, 1.0),
    _length("a4", 350.0, "J4-J5 (Hayati)", "Hayati length of link 4 (J4 axis to J5 axis)"),
    _angle("alpha4", 0.0, "J4-J5 (Hayati)", "Hayati twist of J5 axis about link 4 (x4)"),
    _angle("beta4", 0.0, "J4-J5 (Hayati)", "Hayati tilt of J5 axis about y4"),
    _angle("offset5", 0.0, "J5", "J5 encoder offset", 15.0, 1.0),
    _length("tool_x", 50.0, "tool", "marker-body origin in the J5 frame, x", 100.0, 1.0),
    _length("tool_y", 0.0, "tool", "marker-body origin in the J5 frame, y", 100.0, 1.0),
    _length("tool_z", 0.0, "tool", "marker-body origin in the J5 frame, z", 100.0, 1.0),
    _angle("tool_rz", 0.0, "tool", "marker-body rotation about J5-frame z (= J5 axis)", 30.0, 1.0),
    _angle("tool_ry", 0.0, "tool", "marker-body rotation about y", 30.0, 1.0),
    _angle("tool_rx", 0.0, "tool", "marker-body rotation about x", 30.0, 1.0),
)

CHAIN_NAMES: tuple[str, ...] = tuple(spec.name for spec in CHAIN)
CHAIN_INDEX: dict[str, int] = {name: i for i, name in enumerate(CHAIN_NAMES)}
N_CHAIN = len(CHAIN)

#: Order in which the pivoted QR prefers to keep parameters (first = most preferred).
#: Encoder offsets first (a relative encoder always needs its offset), then the full
#: tracker-to-base and marker-body transforms (every user has them), then the link
#: geometry in chain order. See ``study.identification.identifiability.select_identifiable``.
PREFERENCE_ORDER: tuple[str, ...] = (
    "offset1", "offset2", "offset4", "offset5",
    "base_x", "base_y", "base_z", "base_rx", "base_ry", "base_rz",
    "tool_x", "tool_y", "tool_z", "tool_rx", "tool_ry", "tool_rz",
    "d1", "a1", "alpha1", "a2", "theta3", "d3", "a3", "alpha3", "a4", "alpha4", "beta4",
)


@dataclass(frozen=True)
class ShownParameters:
    """How a report shows a model's parameters, for any robot.

    Attributes
    ----------
    names, units : list of str
        Per parameter, in model order.
    factors : ndarray, shape (p,)
        Multiply a value in the model's units by these to get the shown ``units``.
    nominal : ndarray, shape (p,)
        Nominal values in the model's units.
    """

    names: list[str]
    units: list[str]
    factors: np.ndarray
    nominal: np.ndarray


@dataclass(frozen=True)
class CalibrationModel:
    """A subset of the chain parameters that calibration identifies.

    Attributes
    ----------
    name : str
        ``"paper18"`` or ``"full"`` (or a user-defined name).
    parameter_names : tuple of str
        Identified parameters, in chain order.
    description : str
        One line on what the model is.

    """

    name: str
    parameter_names: tuple[str, ...]
    description: str

    def __post_init__(self) -> None:
        unknown = [n for n in self.parameter_names if n not in CHAIN_INDEX]
        if unknown:
            raise ValueError(f"model {self.name!r}: unknown parameter(s) {unknown}; "
                             f"choose from {list(CHAIN_NAMES)}")
        if len(set(self.parameter_names)) != len(self.parameter_names):
            raise ValueError(f"model {self.name!r}: duplicate parameter names")

    @property
    def indices(self) -> np.ndarray:
        """Positions of the model's parameters in the chain vector, shape ``(p,)``."""
        return np.array([CHAIN_INDEX[n] for n in self.parameter_names], dtype=np.intp)

    @property
    def n_parameters(self) -> int:
        """Number of identified parameters ``p``."""
        return len(self.parameter_names)

    @property
    def specs(self) -> tuple[ParameterSpec, ...]:
        """The model's parameter specifications, in model order."""
        return tuple(CHAIN[i] for i in self.indices)

    def shown(self) -> ShownParameters:
        """Names, display units (mm, deg) and nominal values (mm, rad) of the parameters."""
        specs = self.specs
        return ShownParameters([s.name for s in specs], [s.unit for s in specs],
                               np.array([s.display_factor for s in specs]),
                               np.array([s.nominal for s in specs]))


def _in_chain_order(names: Iterable[str]) -> tuple[str, ...]:
    wanted = set(names)
    return tuple(n for n in CHAIN_NAMES if n in wanted)


#: The identifiable set: what
#: ``study.identification.identifiability.select_identifiable`` keeps from the chain
#: with ``PREFERENCE_ORDER`` (a test recomputes it). Dropped, with the reason:
#: ``base_rz`` (the same motion as ``offset1``), ``tool_rz`` (``offset5`` plus a tool shift),
#: ``tool_z`` and ``d1`` (a shift along the pitch axis, which J1, J4 and J5 share, is a base
#: shift), ``a3`` (the ideal parallelogram's coupler keeps its orientation, so shifting the
#: J4 axis on the coupler equals shifting the J2 axis on link 1, which ``a1`` already does).
FULL_PARAMETERS: tuple[str, ...] = _in_chain_order(
    n for n in CHAIN_NAMES if n not in {"base_rz", "tool_z", "tool_rz", "d1", "a3"})

#: The four axis-misalignment parameters of J1 and J4 that the paper's 18-parameter model
#: leaves out (models/README.md explains the choice): ``alpha1`` (twist of J1 against link 1,
#: i.e. J1 not perpendicular to J2), ``theta3`` and ``alpha3`` (direction of the J4 axis on
#: the parallelogram's coupler) and ``alpha4`` (twist of J4 against link 4).
MISALIGNMENT_J1_J4: tuple[str, ...] = ("alpha1", "theta3", "alpha3", "alpha4")

MODELS: dict[str, CalibrationModel] = {
    "full": CalibrationModel("full", FULL_PARAMETERS,
                             "the whole identifiable set of the chain"),
    "paper18": CalibrationModel(
        "paper18",
        tuple(n for n in FULL_PARAMETERS if n not in MISALIGNMENT_J1_J4),
        "the paper's model: identifiable set without the J1/J4 axis misalignments"),
}
DEFAULT_MODEL = "paper18"


def get_model(model: str | CalibrationModel) -> CalibrationModel:
    """Return a calibration model by name (or pass one through).

    Raises
    ------
    ValueError
        If the name is unknown; the message lists the known models.

    """
    if isinstance(model, CalibrationModel):
        return model
    try:
        return MODELS[model]
    except KeyError:
        raise ValueError(f"unknown model {model!r}; choose one of {sorted(MODELS)}") from None


class Parameters:
    """Values of all chain parameters (mm, rad), immutable.

    Construct with :meth:`nominal`, :meth:`from_vector` or :meth:`from_dict`.
    """

    __slots__ = ("_values",)

    def __init__(self, values: Sequence[float] | np.ndarray) -> None:
        arr = np.array(values, dtype=float).reshape(-1)
        if arr.shape != (N_CHAIN,):
            raise ValueError(f"chain parameter vector must have length {N_CHAIN}, got "
                             f"{arr.size}; use Parameters.from_vector(vec, model) for a model")
        if not np.all(np.isfinite(arr)):
            bad = [CHAIN_NAMES[i] for i in np.flatnonzero(~np.isfinite(arr))]
            raise ValueError(f"parameter values must be finite; not finite: {bad}")
        arr.setflags(write=False)
        self._values = arr

    @classmethod
    def nominal(cls) -> Parameters:
        """The design geometry."""
        return cls([spec.nominal for spec in CHAIN])

    @staticmethod
    def nominal_specs() -> tuple[ParameterSpec, ...]:
        """Specifications of the chain parameters, in chain order."""
        return CHAIN

    @classmethod
    def from_vector(cls, vector: Sequence[float] | np.ndarray,
                    model: str | CalibrationModel | None = None,
                    base: Parameters | None = None) -> Parameters:
        """Build from a vector (mm, rad).

        Parameters
        ----------
        vector : array_like, shape (p,)
            The chain vector (``p = 27``) when ``model`` is None, else the model's parameters
            in model order.
        model : str or CalibrationModel, optional
            Which parameters ``vector`` holds.
        base : Parameters, optional
            Values for the parameters outside ``model`` (default: nominal).

        Raises
        ------
        ValueError
            If the length does not match; the message gives both lengths.

        """
        vec = np.asarray(vector, dtype=float).reshape(-1)
        if model is None:
            return cls(vec)
        m = get_model(model)
        if vec.size != m.n_parameters:
            raise ValueError(f"model {m.name!r} has {m.n_parameters} parameters, got a vector "
                             f"of length {vec.size}")
        values = (base or cls.nominal()).vector.copy()
        values[m.indices] = vec
        return cls(values)

    @classmethod
    def from_dict(cls, values: Mapping[str, float], display_units: bool = True,
                  base: Parameters | None = None) -> Parameters:
        """Build from ``{name: value}``; missing names take ``base`` (default nominal) values.

        ``display_units=True`` means angles are in degrees (as in ``truth.json``).
        """
        unknown = sorted(set(values) - set(CHAIN_NAMES))
        if unknown:
            raise ValueError(f"unknown parameter name(s) {unknown}; known: {list(CHAIN_NAMES)}")
        vec = (base or cls.nominal()).vector.copy()
        for name, value in values.items():
            spec = CHAIN[CHAIN_INDEX[name]]
            vec[CHAIN_INDEX[name]] = float(value) / (spec.display_factor if display_units else 1)
        return cls(vec)

    @property
    def vector(self) -> np.ndarray:
        """Chain vector, shape ``(27,)``, mm and rad (read-only view)."""
        return self._values

    def to_vector(self, model: str | CalibrationModel | None = None) -> np.ndarray:
        """Vector of the chain (``model=None``) or of one model's parameters (a copy)."""
        if model is None:
            return self._values.copy()
        return self._values[get_model(model).indices].copy()

    def to_dict(self, display_units: bool = True) -> dict[str, float]:
        """``{name: value}`` in display units (mm, deg) or internal units (mm, rad)."""
        return {spec.name: float(v * (spec.display_factor if display_units else 1.0))
                for spec, v in zip(CHAIN, self._values, strict=True)}

    def __getitem__(self, name: str) -> float:
        """Internal-unit value of one parameter."""
        try:
            return float(self._values[CHAIN_INDEX[name]])
        except KeyError:
            raise KeyError(f"unknown parameter {name!r}; known: {list(CHAIN_NAMES)}") from None

    def replace(self, **values: float) -> Parameters:
        """Copy with some parameters changed (internal units)."""
        return Parameters.from_dict(values, display_units=False, base=self)

    def perturbed(self, rng: np.random.Generator, scale: float = 1.0,
                  names: Iterable[str] | None = None) -> Parameters:
        """Copy with Gaussian deviations ``scale * expected_deviation`` on ``names``.

        Parameters
        ----------
        rng : numpy.random.Generator
            The only source of randomness.
        scale : float
            Multiplies each parameter's expected deviation.
        names : iterable of str, optional
            Parameters to perturb (default: all chain parameters).

        """
        idx = np.arange(N_CHAIN) if names is None else np.array(
            [CHAIN_INDEX[n] for n in names], dtype=np.intp)
        dev = np.array([CHAIN[i].expected_deviation for i in idx])
        vec = self._values.copy()
        vec[idx] += scale * dev * rng.standard_normal(idx.size)
        return Parameters(vec)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Parameters) and bool(np.array_equal(self._values,
                                                                     other._values))

    def __hash__(self) -> int:
        return hash(self._values.tobytes())

    def __repr__(self) -> str:
        changed = {n: round(v, 6) for n, v in self.to_dict().items()
                   if v != Parameters.nominal().to_dict()[n]}
        return f"Parameters(changed from nominal: {changed})"


def bounds(model: str | CalibrationModel | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper bounds (mm, rad), shapes ``(p,)``, for the chain or a model."""
    specs = CHAIN if model is None else get_model(model).specs
    lower = np.array([s.nominal - s.half_range for s in specs])
    upper = np.array([s.nominal + s.half_range for s in specs])
    return lower, upper


def expected_deviations(model: str | CalibrationModel | None = None) -> np.ndarray:
    """Expected deviation of each parameter (mm, rad), shape ``(p,)``."""
    specs = CHAIN if model is None else get_model(model).specs
    return np.array([s.expected_deviation for s in specs])
