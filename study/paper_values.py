"""Numbers reported by Horne & Notash (the paper's Tables 2, 5, 8, 9, 11, 14 and 15).

RMS translation in mm and rotation in deg, as (initial, final, verification); times in s.
"""

from __future__ import annotations

CALIBRATION = {
    "A": {
        "Full set": ((25.36, 6.24, 7.08), (2.77, 1.18, 1.45)),
        "Average": ((25.32, 6.30, 7.32), (2.79, 1.15, 1.45)),
        "O1": ((25.52, 6.66, 6.89), (2.56, 1.13, 1.50)),
        "O2": ((25.71, 6.59, 6.91), (2.88, 1.30, 1.45)),
        "O3": ((25.83, 6.50, 6.80), (2.89, 1.28, 1.46)),
        "O4": ((25.82, 6.50, 6.80), (2.89, 1.28, 1.46)),
        "O5": ((25.76, 6.30, 6.73), (2.79, 1.18, 1.47)),
    },
    "B": {
        "Full set": ((25.29, 7.55, 8.01), (3.01, 1.66, 1.34)),
        "Average": ((25.27, 5.89, 7.13), (3.05, 1.66, 1.34)),
        "O1": ((25.38, 7.36, 7.88), (3.11, 1.72, 1.33)),
        "O2": ((26.26, 6.69, 7.41), (3.05, 1.81, 1.32)),
        "O3": ((26.03, 6.69, 7.22), (3.19, 1.86, 1.33)),
        "O4": ((26.26, 6.69, 7.41), (3.05, 1.81, 1.32)),
        "O5": ((26.04, 6.26, 7.49), (3.03, 1.61, 1.32)),
    },
}

#: Elimination search time per criterion (s): Table 2 (A) and Table 11 (B).
ELIMINATION_SECONDS = {"A": {"O1": 39, "O2": 40, "O3": 38, "O4": 40, "O5": 37},
                       "B": {"O1": 4.28 * 3600, "O2": 2.75 * 3600, "O3": 4.15 * 3600,
                             "O4": 2.73 * 3600, "O5": 2.39 * 3600}}
#: Exhaustive search time per criterion (s), Table 5.
EXHAUSTIVE_SECONDS = {"O1": 3.52 * 3600, "O2": 3.86 * 3600, "O3": 3.98 * 3600,
                      "O4": 5.54 * 3600, "O5": 6.07 * 3600}
#: The paper found elimination's selection equal to exhaustive's for every criterion.
ELIMINATION_EQUALS_EXHAUSTIVE = {"O1": True, "O2": True, "O3": True, "O4": True, "O5": True}
