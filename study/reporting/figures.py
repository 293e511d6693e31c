"""Figures of the study (matplotlib, headless Agg backend); each returns the file it wrote."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from sim.dataset import measured_poses
from study.experiments.protocol import StudyResult
from study.identification.indices import CRITERIA

METHOD_MARKERS = {"elimination": "o", "exhaustive": "s", "greedy": "^", "exchange": "D"}


def pools_3d(study: StudyResult, path: Path) -> Path:
    """Platform positions of each pool in the tracker frame, O1's selection highlighted."""
    fig = plt.figure(figsize=(5.5 * len(study.cases), 5))
    for i, case in enumerate(study.cases):
        ax = fig.add_subplot(1, len(study.cases), i + 1, projection="3d")
        pos = measured_poses(case.pool)[:, :3, 3]
        chosen = np.zeros(len(pos), dtype=bool)
        chosen[case.elimination["O1"].selected] = True
        ax.scatter(*pos[~chosen].T, c="tab:red", marker="x", label="not selected")
        ax.scatter(*pos[chosen].T, c="tab:blue", marker="o", label="selected (O1, elimination)")
        ver = measured_poses(study.verification)[:, :3, 3]
        ax.scatter(*ver.T, c="0.7", s=4, label="verification poses")
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("y (mm)")
        ax.set_zlabel("z (mm)")
        ax.set_title(f"case {case.spec.name}: {case.spec.k} of {case.spec.pool}")
        ax.legend(loc="upper left", fontsize=7)
    fig.suptitle("Calibration pools in the tracker frame")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def elimination_traces(study: StudyResult, path: Path) -> Path:
    """Each criterion's value along the elimination, relative to the full pool."""
    fig, axes = plt.subplots(1, len(study.cases), figsize=(5.5 * len(study.cases), 4),
                             squeeze=False)
    for ax, case in zip(axes[0], study.cases, strict=True):
        for c in CRITERIA:
            trace = np.array(case.elimination[c].trace)
            ax.plot(np.arange(trace.size), trace / trace[0], label=c, marker=".")
        ax.set_xlabel("poses removed")
        ax.set_ylabel("criterion / value of the full pool")
        ax.set_title(f"case {case.spec.name}: elimination {case.spec.pool} -> {case.spec.k}")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def error_distributions(study: StudyResult, path: Path) -> Path:
    """Verification RMS and true accuracy of random subsets vs each criterion's selection."""
    quantities = (("translation_verification_mm", "verification RMS translation (mm)"),
                  ("true_translation_mm", "true accuracy, translation (mm)"),
                  ("rotation_verification_deg", "verification RMS rotation (deg)"),
                  ("true_rotation_deg", "true accuracy, rotation (deg)"))
    fig, axes = plt.subplots(len(study.cases), len(quantities),
                             figsize=(4 * len(quantities), 3.4 * len(study.cases)),
                             squeeze=False)
    for row, case in zip(axes, study.cases, strict=True):
        for ax, (key, label) in zip(row, quantities, strict=True):
            random = [r.flat()[key] for r in case.calibrations if r.method == "random"]
            ax.boxplot([random], positions=[0], widths=0.5)
            ax.scatter(np.zeros(len(random)), random, c="0.5", s=10, zorder=3)
            for j, c in enumerate(CRITERIA, start=1):
                for method, marker in METHOD_MARKERS.items():
                    vals = [r.flat()[key] for r in case.calibrations
                            if r.method == method and r.criterion == c]
                    if vals:
                        ax.scatter([j], vals, marker=marker, facecolors="none",
                                   edgecolors=f"C{list(METHOD_MARKERS).index(method)}",
                                   label=method if j == 1 else None)
            full = next(r.flat()[key] for r in case.calibrations if r.method == "full")
            ax.axhline(full, color="k", lw=0.8, ls="--", label="full pool")
            ax.set_xticks(range(len(CRITERIA) + 1), ["random", *CRITERIA])
            ax.set_title(f"case {case.spec.name}: {label}", fontsize=9)
            ax.grid(alpha=0.3)
        row[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
