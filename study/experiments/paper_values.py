"""Numbers reported by Horne & Notash: index Tables 1-5 and 10-13, calibration Tables 8, 9, 14, 15.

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
ELIMINATION_SECONDS: dict[str, dict[str, float]] = {
    "A": {"O1": 39, "O2": 40, "O3": 38, "O4": 40, "O5": 37},
    "B": {"O1": 4.28 * 3600, "O2": 2.75 * 3600, "O3": 4.15 * 3600, "O4": 2.73 * 3600,
          "O5": 2.39 * 3600}}
#: Exhaustive search time per criterion (s), Table 5.
EXHAUSTIVE_SECONDS = {"O1": 3.52 * 3600, "O2": 3.86 * 3600, "O3": 3.98 * 3600,
                      "O4": 5.54 * 3600, "O5": 6.07 * 3600}

#: The paper's index tables (eigenvalues of JᵀJ, lengths in metres: see
#: study.identification.conventions).
#: Per table and criterion: the printed columns. Baseline and random-search tables give
#: (average, SD, max, min); baseline tables add "full" (the whole pool); elimination and
#: exhaustive tables give (initial, final).
_STATS = ("average", "sd", "max", "min")
INDEX_TABLES: dict[int, dict[str, dict[str, float]]] = {
    1: {c: {"full": f, **dict(zip(_STATS, s, strict=True))} for c, f, s in (
        ("O1", 6.531e-01, (4.863e-01, 2.796e-02, 5.173e-01, 4.225e-01)),
        ("O2", 8.327e-05, (6.459e-05, 1.661e-05, 8.780e-05, 3.521e-05)),
        ("O3", 8.709e-03, (6.143e-03, 1.527e-03, 8.151e-03, 3.658e-03)),
        ("O4", 7.252e-07, (4.914e-07, 1.620e-07, 6.861e-07, 1.326e-07)),
        ("O5", 7.145e-03, (4.724e-03, 1.327e-03, 6.555e-03, 2.483e-03)))},
    2: {c: {"initial": i, "final": f} for c, i, f in (
        ("O1", 6.531e-01, 5.495e-01), ("O2", 8.327e-05, 1.079e-04),
        ("O3", 8.709e-03, 8.383e-03), ("O4", 7.252e-07, 9.032e-07),
        ("O5", 7.145e-03, 6.759e-03))},
    3: {c: dict(zip(_STATS, s, strict=True)) for c, s in (
        ("O1", (5.178e-01, 1.107e-02, 5.327e-01, 4.942e-01)),
        ("O2", (9.921e-05, 3.672e-06, 1.040e-04, 9.291e-05)),
        ("O3", (7.682e-03, 3.792e-04, 8.193e-03, 6.956e-03)),
        ("O4", (7.222e-07, 7.455e-08, 8.671e-07, 6.344e-07)),
        ("O5", (6.193e-03, 3.074e-04, 6.576e-03, 5.726e-03)))},
    4: {c: dict(zip(_STATS, s, strict=True)) for c, s in (
        ("O1", (5.312e-01, 7.078e-03, 5.472e-01, 5.234e-01)),
        ("O2", (1.050e-04, 1.394e-06, 1.068e-04, 1.019e-04)),
        ("O3", (8.175e-03, 6.021e-05, 8.323e-03, 8.113e-03)),
        ("O4", (8.575e-07, 1.968e-08, 8.837e-07, 8.154e-07)),
        ("O5", (6.583e-03, 8.209e-05, 6.692e-03, 6.410e-03)))},
    5: {c: {"initial": i, "final": f} for c, i, f in (
        ("O1", 4.848e-01, 5.495e-01), ("O2", 8.331e-05, 1.079e-04),
        ("O3", 6.500e-03, 8.383e-03), ("O4", 5.415e-07, 9.033e-07),
        ("O5", 5.361e-03, 6.760e-03))},
    10: {c: {"full": f, **dict(zip(_STATS, s, strict=True))} for c, f, s in (
        ("O1", 3.183, (1.530, 8.431e-02, 1.661, 1.382)),
        ("O2", 9.479e-05, (9.630e-05, 1.238e-05, 1.201e-04, 8.034e-05)),
        ("O3", 4.990e-02, (2.481e-02, 2.069e-03, 2.822e-02, 2.079e-02)),
        ("O4", 4.730e-06, (2.127e-06, 8.396e-07, 3.5318e-06, 1.140e-06)),
        ("O5", 4.008e-02, (2.008e-02, 3.560e-03, 2.550e-02, 1.470e-02)))},
    # Table 11 prints O5's initial value as 4.008E-04; Table 10 (the same full pool) gives
    # 4.008E-02, so the printed value is a typo and the full-pool value is used.
    11: {c: {"initial": i, "final": f} for c, i, f in (
        ("O1", 3.183, 2.030), ("O2", 9.479e-05, 1.756e-04), ("O3", 4.990e-02, 4.573e-02),
        ("O4", 4.730e-06, 8.009e-06), ("O5", 4.008e-02, 3.444e-02))},
    12: {c: dict(zip(_STATS, s, strict=True)) for c, s in (
        ("O1", (1.674, 4.350e-02, 1.759, 1.615)),
        ("O2", (1.187e-04, 7.212e-06, 1.294e-04, 1.056e-04)),
        ("O3", (3.194e-02, 2.546e-03, 3.455e-02, 2.736e-02)),
        ("O4", (3.684e-06, 4.878e-07, 4.217e-06, 2.841e-06)),
        ("O5", (2.402e-02, 1.363e-03, 2.633e-02, 2.153e-02)))},
    13: {c: dict(zip(_STATS, s, strict=True)) for c, s in (
        ("O1", (1.722, 2.561e-02, 1.772, 1.686)),
        ("O2", (1.342e-04, 5.159e-06, 1.463e-04, 1.268e-04)),
        ("O3", (3.482e-02, 1.090e-03, 3.702e-02, 3.271e-02)),
        ("O4", (4.506e-06, 2.604e-07, 5.024e-06, 4.155e-06)),
        ("O5", (2.625e-02, 5.925e-04, 2.756e-02, 2.548e-02)))},
}
#: Case -> (baseline table, elimination table): where the full-pool values and the
#: elimination's initial/final values are.
INDEX_TABLES_OF_CASE = {"A": (1, 2), "B": (10, 11)}
#: Table 8 and 14's spread rows (RMS over the 10 random subsets), (translation, rotation) as
#: (initial, final, verification).
CALIBRATION_SPREAD = {
    "A": {"SD": ((0.54, 0.25, 0.40), (0.14, 0.09, 0.02)),
          "Max": ((26.03, 6.64, 8.07), (3.00, 1.29, 1.51)),
          "Min": ((24.18, 5.92, 6.74), (2.57, 0.97, 1.45))},
    "B": {"SD": ((0.46, 0.66, 0.32), (0.22, 0.34, 0.03)),
          "Max": ((25.90, 6.91, 7.72), (3.53, 2.49, 1.44)),
          "Min": ((24.51, 4.60, 6.57), (2.72, 1.27, 1.32))},
}


def full_set_text(case: str = "A") -> str:
    """The paper's full-set calibration row as ``"25.36 / 6.24 / 7.08 mm, 2.77 / ... deg"``."""
    translation, rotation = CALIBRATION[case]["Full set"]
    return (" / ".join(f"{v:.2f}" for v in translation) + " mm, "
            + " / ".join(f"{v:.2f}" for v in rotation) + " deg")
