"""The names the harness offers on the command line, apart from the machinery behind them.

The argument parsers (and so ``python -m study --help``) import these and nothing heavy;
each module that owns a name imports it from here, so every name has one definition
(``tests/test_public_api.py`` checks that the registries agree).
"""

from __future__ import annotations

import argparse

#: Observability indices.
CRITERIA: tuple[str, ...] = ("O1", "O2", "O3", "O4", "O5")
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
#: The paper's objective (eq. 7), used by ``reproduce`` to reproduce its tables.
PAPER_OBJECTIVE = "unweighted"
#: The paper's two selection cases: name -> (pool, k).
CASES: dict[str, tuple[int, int]] = {"15of20": (20, 15), "50of100": (100, 50)}
#: Selection searches (registered in :mod:`study.selection.search`).
SEARCHES: tuple[str, ...] = ("elimination", "random", "exhaustive", "greedy", "exchange",
                             "exact")
#: Reinforcement-learning algorithms of ``env-train``.
ALGORITHMS: tuple[str, ...] = ("maskable-ppo", "ppo", "sac")
#: Benchmarks of ``bench`` (registered in :mod:`study.bench`).
BENCHMARK_NAMES: tuple[str, ...] = ("kinematics", "select", "calibrate", "sim", "montecarlo",
                                    "env", "zscores", "exact", "multistart", "threads")


def add_convention_arguments(parser: argparse.ArgumentParser, several: bool = False) -> None:
    """The four convention options plus ``--conventions``, on every command with indices."""
    parser.add_argument(
        "--conventions", default=DEFAULT_PRESET, metavar="PRESET" + (",..." if several else ""),
        help=("comma-separated presets, each evaluated on the same trials: "
              if several else "preset: ") + f"{'|'.join(CONVENTION_PRESETS)} (default: "
        "%(default)s; paper = m, gram, none, none; raw = mm, singular, none, none; weighted = "
        "m, gram, noise, expected)")
    parser.add_argument("--length-unit", choices=LENGTH_UNITS,
                        help="override the preset's unit of lengths in the blocks")
    parser.add_argument("--spectrum", choices=SPECTRA,
                        help="override the preset's spectrum: singular (of J) | gram (of JᵀJ)")
    parser.add_argument("--row-weighting", choices=ROW_WEIGHTINGS,
                        help="override the preset's row weighting")
    parser.add_argument("--column-scaling", choices=COLUMN_SCALINGS,
                        help="override the preset's column scaling")
