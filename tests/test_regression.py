"""Regression on recovered parameters, RMS values and true accuracy for fixed seeds.

The reference numbers live in ``tests/data/regression.json``. A change that moves any of
them by more than the tolerances below fails here. To accept a deliberate change, run
``UPDATE_REGRESSION=1 python -m pytest tests/test_regression.py`` and commit the new file
with a note on why the numbers moved.
"""

import json
import os
from pathlib import Path

import numpy as np
import pytest

from sim.dataset import encoder_angles, measured_poses
from sim.simulate import simulate
from study.calibration import calibrate, model_errors, rms_of
from study.calibration.accuracy import grid_for_record

REFERENCE = Path(__file__).parent / "data" / "regression.json"
CASES = {"clean": 21, "paper": 22}
RTOL, ATOL = 1e-6, 1e-8       # far below any physical change, far above rounding


def run_case(scenario: str, seed: int) -> dict:
    data = simulate(scenario, 20, 110, seed=seed)
    result = calibrate(encoder_angles(data.poses), measured_poses(data.poses))
    verification = rms_of(model_errors(encoder_angles(data.verification),
                                       measured_poses(data.verification), result.parameters))
    return {
        "parameters": {s.name: float(v * s.display_factor)
                       for s, v in zip(result.model.specs, result.x, strict=True)},
        "std": {s.name: float(v * s.display_factor)
                for s, v in zip(result.model.specs, result.std, strict=True)},
        "rms": {"initial": result.initial.to_dict(), "final": result.final.to_dict(),
                "verification": verification.to_dict()},
        "true_accuracy": grid_for_record(data.truth).evaluate(result.parameters).to_dict(),
    }


def flatten(tree, prefix=""):
    for key, value in tree.items():
        if isinstance(value, dict):
            yield from flatten(value, f"{prefix}{key}.")
        else:
            yield f"{prefix}{key}", value


@pytest.mark.parametrize("scenario", sorted(CASES))
def test_recovered_parameters_match_reference(scenario):
    current = run_case(scenario, CASES[scenario])
    if os.environ.get("UPDATE_REGRESSION"):
        stored = json.loads(REFERENCE.read_text()) if REFERENCE.exists() else {}
        stored[scenario] = current
        REFERENCE.write_text(json.dumps(stored, indent=2, sort_keys=True) + "\n")
        pytest.skip("reference updated")
    reference = json.loads(REFERENCE.read_text())[scenario]
    ref, cur = dict(flatten(reference)), dict(flatten(current))
    assert ref.keys() == cur.keys()
    for key in ref:
        assert np.isclose(cur[key], ref[key], rtol=RTOL, atol=ATOL), (key, cur[key], ref[key])
