"""The names the harness offers on the command line, apart from the machinery behind them.

The argument parsers (and so ``python -m study --help``) import these and nothing heavy;
each module that owns a name imports it from here, so every name has one definition
(``tests/test_public_api.py`` checks that the registries agree).
"""

from __future__ import annotations

#: Observability indices.
CRITERIA: tuple[str, ...] = ("O1", "O2", "O3", "O4", "O5")
#: Task-space criteria: IA, the predicted mean pose error over a region
#: (:mod:`study.selection.accuracy`).
ACCURACY_CRITERIA: tuple[str, ...] = ("IA",)
#: GA, the predicted worst pose error over a region (:mod:`study.selection.worst_case`):
#: ``select`` and ``montecarlo`` (its searches are its own; the envs and ``plan`` take IA).
WORST_CASE_CRITERIA: tuple[str, ...] = ("GA",)
#: Spectra the indices read: singular values of J, or eigenvalues of JᵀJ.
SPECTRA: tuple[str, ...] = ("singular", "gram")
#: Units of lengths in identification blocks.
LENGTH_UNITS: tuple[str, ...] = ("mm", "m")
ROW_WEIGHTINGS: tuple[str, ...] = ("none", "noise")
COLUMN_SCALINGS: tuple[str, ...] = ("none", "unit", "expected")
#: Index-convention presets (defined in :mod:`study.identification.conventions`).
CONVENTION_PRESETS: tuple[str, ...] = ("paper", "raw", "weighted")
DEFAULT_PRESET = "paper"
#: Calibration objectives.
OBJECTIVES: tuple[str, ...] = ("weighted", "unweighted")
#: The objective of ``calibrate`` unless told otherwise (statistically efficient; its
#: standard deviations are the ones ``bench zscores`` checks).
DEFAULT_OBJECTIVE = "weighted"
#: Family-wise false-rejection rate of ``calibrate --reject-outliers`` (per calibration).
#: The residuals' tails are heavier than the chi-square's (encoder errors do not scale with
#: the tracker's distance): at 1e-3 the test dropped 4 of 800 poses of 20 clean simulated
#: data sets (UR10 poses, Panda points, seeds 0-9); at 1e-5 none of 800 on 20 fresh sets
#: (seeds 10-19), and it found two 2 mm outliers per set exactly in 20 of 20.
OUTLIER_ALPHA = 1e-5
#: The paper's objective (eq. 7), used by ``reproduce`` to reproduce its tables.
PAPER_OBJECTIVE = "unweighted"
#: The paper's two selection cases: name -> (pool, k).
CASES: dict[str, tuple[int, int]] = {"15of20": (20, 15), "50of100": (100, 50)}
#: Selection searches (registered in :mod:`study.selection.search`).
SEARCHES: tuple[str, ...] = ("elimination", "random", "exhaustive", "greedy", "exchange",
                             "exact")
#: Reinforcement-learning algorithms of ``env-train``.
ALGORITHMS: tuple[str, ...] = ("maskable-ppo", "ppo", "sac", "cem")
#: Benchmarks of ``bench`` (registered in :mod:`study.bench`).
BENCHMARK_NAMES: tuple[str, ...] = ("kinematics", "select", "calibrate", "sim", "montecarlo",
                                    "env", "zscores", "exact", "multistart", "threads",
                                    "adequacy", "render", "ga")

