"""The paper's case A on several true robots: how much the study's answers vary by robot."""

from __future__ import annotations

import numpy as np
import pandas as pd

from sim.dataset import encoder_angles, measured_poses
from sim.simulate import simulate
from study.calibration import PAPER_OBJECTIVE
from study.identification.conventions import Conventions, get_conventions
from study.identification.indices import CRITERIA, all_criteria
from study.reporting import paper_values


def seed_spread(scenario: str, seeds: range, pool: int = 20, verification: int = 110,
                conventions: Conventions | None = None, objective: str = PAPER_OBJECTIVE,
                k: int = 15, model: str = "paper18") -> pd.DataFrame:
    """Case A on several robots: full-set calibration, full-pool indices, elimination = exhaustive.

    One row per seed: RMS initial/final/verification of the full-set calibration (mm, deg),
    each criterion's full-pool value over the paper's (Table 1), and whether elimination
    found the exhaustive optimum of ``k`` of ``pool`` for each criterion.
    """
    from study.calibration.outcome import calibration_outcome
    from study.selection import Problem, elimination, exhaustive_all

    conventions = conventions or get_conventions()
    paper_full = paper_values.INDEX_TABLES[1]
    rows = []
    for seed in seeds:
        data = simulate(scenario, pool, verification, seed=seed)
        q = encoder_angles(data.poses)
        out = calibration_outcome(q, measured_poses(data.poses), model, objective,
                                  (encoder_angles(data.require_verification()),
                                   measured_poses(data.require_verification())))
        result, ver = out.result, out.verified()
        problem = Problem(conventions.blocks(q, model).blocks, "O1", conventions.spectrum)
        values, _ = all_criteria(problem.blocks, conventions.spectrum)
        exhaustive = exhaustive_all(problem, k)
        same = {c: bool(np.array_equal(elimination(problem.with_criterion(c), k).selected,
                                       exhaustive[c].selected)) for c in CRITERIA}
        rows.append([seed, result.initial.translation_mm, result.final.translation_mm,
                     ver.translation_mm, result.initial.rotation_deg, result.final.rotation_deg,
                     ver.rotation_deg, *[values[c] / paper_full[c]["full"] for c in CRITERIA],
                     *[same[c] for c in CRITERIA]])
    return pd.DataFrame(rows, columns=[
        "seed", "Transl. initial (mm)", "Transl. final (mm)", "Transl. verification (mm)",
        "Rot. initial (deg)", "Rot. final (deg)", "Rot. verification (deg)",
        *[f"{c} full / paper" for c in CRITERIA], *[f"{c} elim = exh" for c in CRITERIA]])
