"""Validation of a platform ``truth.json`` record, whole, before it is typed.

Every chain parameter in ``true`` and ``nominal`` numeric, finite and within 10 m or rad,
nothing unknown; ``extra_errors`` with known keys and shapes only; the run's seed, scenario
and noise scale (:func:`check_run_fields`, shared with a serial ``robot.json``). A bad record
is one :class:`~sim.errors.DataSetError` naming the file and the key.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from sim.errors import DataSetError
from sim.inputs import MAX_SEED

#: The extra error sources of ``truth.json`` and their shapes (numbers, mm and deg).
EXTRA_ERROR_SHAPES: dict[str, tuple[int, ...]] = {
    "j1_tilt_deg": (2,), "j4_tilt_deg": (2,), "bar2_delta_mm": (), "marker_errors_mm": (3, 3),
    "pivot_spacing_mm": (), "clearance_deg": (), "clearance_transition_nm": ()}


def _numbers(value: Any, shape: tuple[int, ...], where: str) -> None:
    def bad(v: Any) -> bool:
        return isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v)

    if not shape:
        if bad(value):
            raise DataSetError(f"{where} must be a finite number, got {value!r}")
        return
    if not isinstance(value, list) or len(value) != shape[0]:
        raise DataSetError(f"{where} must be a list of {shape[0]}, got {value!r}")
    for i, item in enumerate(value):
        _numbers(item, shape[1:], f"{where}[{i}]")


def check_run_fields(doc: dict[str, Any], path: Path | str) -> None:
    """Check the run's ``seed``, ``scenario`` and ``noise_scale`` where ``doc`` has them.

    The seed an integer in 0..2^63 - 1, the scenario a name, the noise scale finite >= 0
    (one-line :class:`DataSetError` otherwise).
    """
    seed = doc.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= MAX_SEED:
        raise DataSetError(f"{path}: seed must be an integer from 0 to 2^63 - 1, got "
                           f"{seed!r}")
    scenario = doc.get("scenario", "clean")
    if not isinstance(scenario, str) or not scenario:
        raise DataSetError(f"{path}: scenario must be a scenario's name, got {scenario!r}")
    noise = doc.get("noise_scale", 1.0)
    if isinstance(noise, bool) or not isinstance(noise, int | float) or \
            not 0 <= noise < float("inf"):
        raise DataSetError(f"{path}: noise_scale must be a finite number >= 0, got {noise!r}")


#: Largest magnitude of a chain parameter in ``truth.json`` (mm or rad): 10 m, far beyond the
#: platform's size.
MAX_PARAMETER = 10_000.0


def check_truth(truth: Any, path: Path | str) -> None:
    """Validate a ``truth.json`` record whole (one-line :class:`DataSetError` otherwise).

    Every chain parameter in ``true`` and ``nominal``, numeric and finite, and nothing else;
    ``extra_errors`` with known keys and shapes only; ``seed`` an integer.
    """
    from sim.parameters import CHAIN_NAMES

    if not isinstance(truth, dict):
        raise DataSetError(f"{path}: must hold a JSON object, got {type(truth).__name__}")
    for key in ("scenario", "seed", "true", "nominal"):
        if key not in truth:
            raise DataSetError(f"{path}: missing key {key!r}")
    check_run_fields(truth, path)
    for key in ("true", "nominal"):
        values = truth[key]
        if not isinstance(values, dict):
            raise DataSetError(f"{path}: {key!r} must be an object of parameter values")
        missing = [n for n in CHAIN_NAMES if n not in values]
        unknown = sorted(set(values) - set(CHAIN_NAMES))
        if missing or unknown:
            raise DataSetError(f"{path}: {key!r} " + (f"lacks {missing}" if missing else
                                                       f"has unknown parameters {unknown}"))
        for name in CHAIN_NAMES:
            _numbers(values[name], (), f"{path}: {key}.{name}")
            if abs(values[name]) > MAX_PARAMETER:
                raise DataSetError(f"{path}: {key}.{name} = {values[name]:g} is not a "
                                   f"parameter of this robot (more than {MAX_PARAMETER:g} mm "
                                   "or rad)")
    extra = truth.get("extra_errors", {})
    if not isinstance(extra, dict):
        raise DataSetError(f"{path}: 'extra_errors' must be an object")
    unknown = sorted(set(extra) - set(EXTRA_ERROR_SHAPES))
    if unknown:
        raise DataSetError(f"{path}: unknown extra error(s) {unknown}; known: "
                           f"{sorted(EXTRA_ERROR_SHAPES)}")
    for key, value in extra.items():
        _numbers(value, EXTRA_ERROR_SHAPES[key], f"{path}: extra_errors.{key}")
    if extra.get("clearance_deg", 0.0) < 0 or extra.get("clearance_transition_nm", 1.0) <= 0:
        raise DataSetError(f"{path}: extra_errors.clearance_deg must be >= 0 and "
                           f"clearance_transition_nm > 0, got {extra.get('clearance_deg')} "
                           f"and {extra.get('clearance_transition_nm')}")
