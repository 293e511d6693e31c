"""Index conventions: the four choices every observability index depends on, as one object.

An index of the identification Jacobian is not a property of the poses alone: it changes with
the unit of lengths, with which spectrum the formulas are applied to, and with how rows and
columns are weighted. A harness whose answer flips with the unit has not answered, so these
choices are one named, printed setting (:class:`Conventions`), used by ``select``,
``reproduce``, ``montecarlo`` and the gym environments alike:

- ``length_unit``: ``"mm"`` or ``"m"`` (angles are always radians);
- ``spectrum``: ``"singular"`` (singular values of J, the formulas as written) or ``"gram"``
  (eigenvalues of JᵀJ);
- ``row_weighting``: ``"none"`` or ``"noise"`` (rows divided by the tracker's noise std);
- ``column_scaling``: ``"none"``, ``"unit"`` (unit-norm columns) or ``"expected"`` (columns
  times each parameter's expected deviation).

Presets (``--conventions NAME``):

- ``paper``: m, gram, none, none. The paper's index tables (Tables 1-5, 10-13) match this:
  O1, O3, O5 scale linearly with the number of poses (eigenvalues of JᵀJ, not singular values)
  and their magnitudes fit metres. Under millimetres the smallest singular direction is a
  constant rotation of the marker body, the same in every pose, so O2, O3 and O4 barely vary
  between subsets.
- ``raw``: mm, singular, none, none (the harness's internal units, the formulas as written).
- ``weighted``: noise-weighted rows and expected-deviation columns, gram spectrum: every entry
  is dimensionless (the length unit cancels), rows count by how well they are measured and
  columns by how large the parameter's error is expected to be.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np

from sim.parameters import CalibrationModel, Parameters
from study.choices import DEFAULT_PRESET as DEFAULT_PRESET
from study.identification.indices import SPECTRA
from study.identification.jacobian import (
    COLUMN_SCALINGS,
    DEFAULT_NOISE_STD,
    LENGTH_UNITS,
    ROW_WEIGHTINGS,
    IdentificationJacobian,
    identification_jacobian,
)

FIELDS: tuple[str, ...] = ("length_unit", "spectrum", "row_weighting", "column_scaling")
_CHOICES = {"length_unit": LENGTH_UNITS, "spectrum": SPECTRA, "row_weighting": ROW_WEIGHTINGS,
            "column_scaling": COLUMN_SCALINGS}


@dataclass(frozen=True)
class Conventions:
    """How identification Jacobian blocks are turned into index values.

    Attributes
    ----------
    length_unit : {"mm", "m"}
        Unit of translation rows and length columns.
    spectrum : {"singular", "gram"}
        Singular values of J or eigenvalues of JᵀJ.
    row_weighting : {"none", "noise"}
    column_scaling : {"none", "unit", "expected"}
    """

    length_unit: str = "m"
    spectrum: str = "gram"
    row_weighting: str = "none"
    column_scaling: str = "none"

    def __post_init__(self) -> None:
        for name in FIELDS:
            value = getattr(self, name)
            if value not in _CHOICES[name]:
                raise ValueError(f"unknown {name.replace('_', ' ')} {value!r}; choose one of "
                                 f"{list(_CHOICES[name])}")

    @property
    def name(self) -> str:
        """The preset's name if these are a preset's settings, else ``"custom"``."""
        for key, preset in PRESETS.items():
            if preset == self:
                return key
        return "custom"

    @property
    def label(self) -> str:
        """Short name for tables: the preset's, or the four values joined by ``/``."""
        name = self.name
        return name if name != "custom" else "/".join(getattr(self, f) for f in FIELDS)

    def to_dict(self) -> dict[str, str]:
        """``{"name", "length_unit", "spectrum", "row_weighting", "column_scaling"}``."""
        return {"name": self.name, **asdict(self)}

    def describe(self) -> str:
        """One line naming every choice, to print next to every index value."""
        spectrum = ("eigenvalues of JᵀJ" if self.spectrum == "gram"
                    else "singular values of J")
        return (f"conventions {self.name}: lengths in {self.length_unit}, angles in rad, "
                f"spectrum {self.spectrum} ({spectrum}), row weighting {self.row_weighting}, "
                f"column scaling {self.column_scaling}")

    def blocks(self, q: np.ndarray, model: str | CalibrationModel = "paper18",
               params: Parameters | None = None,
               noise_std: tuple[float, float] = DEFAULT_NOISE_STD) -> IdentificationJacobian:
        """Identification Jacobian blocks ``(n_poses, 6, n_params)`` at encoder angles (rad)."""
        return identification_jacobian(q, params, model, self.row_weighting,
                                       self.column_scaling, noise_std, self.length_unit)

    def blocks_of(self, q: np.ndarray, model: Any, expected: np.ndarray | None = None,
                  ) -> np.ndarray:
        """Blocks ``(n, rows, p)`` of any robot's model at nominal under these conventions.

        Parameters
        ----------
        q : ndarray, shape (n, J)
            Joint readings (the platform's encoder angles, rad).
        model : str, CalibrationModel or SerialModel
            The platform's calibration model, or a serial robot's base set (its
            ``convention_blocks``: the same arithmetic on SI blocks).
        expected : ndarray, shape (p,), optional
            A serial robot's expected deviations for ``column_scaling="expected"`` (the
            platform's are its model's).
        """
        if isinstance(model, str | CalibrationModel):
            return self.blocks(q, model).blocks
        return np.asarray(model.convention_blocks(q, self, expected))


PRESETS: dict[str, Conventions] = {
    "paper": Conventions("m", "gram", "none", "none"),
    "raw": Conventions("mm", "singular", "none", "none"),
    "weighted": Conventions("m", "gram", "noise", "expected"),
}
#: The preset every command uses unless told otherwise.


def get_conventions(preset: str | Conventions = DEFAULT_PRESET, **overrides: str | None,
                    ) -> Conventions:
    """A preset by name, with any of the four fields overridden (``None`` keeps the preset's).

    Raises
    ------
    ValueError
        Unknown preset or field value (one line naming the choices).
    """
    if isinstance(preset, Conventions):
        base = preset
    else:
        try:
            base = PRESETS[preset]
        except KeyError:
            raise ValueError(f"unknown conventions preset {preset!r}; choose one of "
                             f"{sorted(PRESETS)}") from None
    unknown = set(overrides) - set(FIELDS)
    if unknown:
        raise ValueError(f"unknown convention field(s) {sorted(unknown)}; use {list(FIELDS)}")
    return replace(base, **{k: v for k, v in overrides.items() if v is not None})


def parse_presets(text: str) -> list[Conventions]:
    """Comma-separated preset names (``"paper,raw,weighted"``) in order; repeats are refused."""
    names = [t.strip() for t in str(text).split(",") if t.strip()]
    if not names:
        raise ValueError("--conventions needs at least one preset name, e.g. paper,raw")
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise ValueError(f"--conventions names {repeated} more than once; give each preset once")
    return [get_conventions(name) for name in names]

