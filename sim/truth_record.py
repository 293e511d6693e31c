"""The ground truth of a simulated data set, typed: what ``truth.json`` holds.

A :class:`TruthRecord` carries everything needed to rebuild the simulated mechanism and to
score a calibration against it: the true chain parameters and extra error sources (as
written, in mm and deg), the nominal parameters, the scenario's error budget including the
MuJoCo model options, the seeds and the rejection counts. ``TruthRecord.from_dict(d)
.to_dict() == d`` for every valid ``truth.json`` (values are kept as written, so the round
trip is exact); :meth:`robot` and :meth:`model_options` rebuild the mechanism.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from sim.truth import TrueRobot

if TYPE_CHECKING:                  # sim.mjcf imports MuJoCo; keep this module light
    from sim.mjcf import ModelOptions

#: Top-level keys every record has, in ``truth.json``'s layout.
CORE_KEYS = ("scenario", "seed", "noise_scale", "version", "true", "nominal", "extra_errors",
             "error_budget", "rejected", "units")


@dataclass(frozen=True)
class TruthRecord:
    """Ground truth of one simulated robot and its data set.

    Attributes
    ----------
    scenario : str
        Name of the error budget.
    seed : int
        Root seed of the robot and its data.
    true, nominal : dict of str to float
        Chain parameters, lengths in mm and angles in deg (as in ``truth.json``).
    extra_errors : dict
        Error sources outside the chain (axis tilts in deg, bar mismatch and marker errors in
        mm, pivot spacing in mm).
    error_budget : dict
        The scenario's settings (:meth:`sim.scenarios.Scenario.summary`), including
        ``model_options``.
    rejected : dict
        Candidate poses rejected per set and reason.
    noise_scale : float
    version : str
        Software version that wrote it.
    units : str
    extra : dict
        Any further top-level keys (e.g. ``study_seed``), kept as they are.
    """

    scenario: str
    seed: int
    true: dict[str, float]
    nominal: dict[str, float]
    extra_errors: dict[str, Any] = field(default_factory=dict)
    error_budget: dict[str, Any] = field(default_factory=dict)
    rejected: dict[str, Any] = field(default_factory=dict)
    noise_scale: float = 1.0
    version: str = ""
    units: str = "lengths mm, angles deg"
    extra: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TruthRecord:
        """A record from a ``truth.json`` object (validate it first: ``check_truth``)."""
        return cls(scenario=data["scenario"], seed=data["seed"], true=dict(data["true"]),
                   nominal=dict(data["nominal"]),
                   extra_errors=dict(data.get("extra_errors", {})),
                   error_budget=dict(data.get("error_budget", {})),
                   rejected=dict(data.get("rejected", {})),
                   noise_scale=data.get("noise_scale", 1.0), version=data.get("version", ""),
                   units=data.get("units", "lengths mm, angles deg"),
                   extra={k: v for k, v in data.items() if k not in CORE_KEYS})

    def to_dict(self) -> dict[str, Any]:
        """The ``truth.json`` object (JSON-ready)."""
        return {"scenario": self.scenario, "seed": self.seed, "noise_scale": self.noise_scale,
                "version": self.version, "true": dict(self.true),
                "nominal": dict(self.nominal), "extra_errors": dict(self.extra_errors),
                "error_budget": dict(self.error_budget), "rejected": dict(self.rejected),
                "units": self.units, **self.extra}

    def robot(self) -> TrueRobot:
        """The true mechanism."""
        return TrueRobot.from_dict({"parameters": self.true, **self.extra_errors})

    def model_options(self) -> ModelOptions:
        """The MuJoCo model options the robot was simulated with (defaults if not recorded)."""
        from sim.mjcf import ModelOptions

        recorded = self.error_budget.get("model_options")
        if recorded is None:                     # written before model options were recorded
            kp = self.error_budget.get("servo_kp")
            return ModelOptions() if kp is None else ModelOptions(servo_kp=float(kp))
        return ModelOptions(**recorded)

    def with_extra(self, **values: Any) -> TruthRecord:
        """A copy with further top-level keys (e.g. ``study_seed``)."""
        return TruthRecord(**{**self.__dict__, "extra": {**self.extra, **values}})
