"""Data-set helpers for the study side: blocks at nominal, pose subsets by id."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from sim.dataset import encoder_angles, load_dataset
from study.identification.conventions import Conventions, get_conventions
from study.identification.jacobian import IdentificationJacobian


def dataset_blocks(directory: Path | str, model: str = "paper18",
                   conventions: Conventions | None = None) -> IdentificationJacobian:
    """Identification blocks of a data set's pool at nominal parameters (rows = poses.csv).

    ``conventions`` default to the ``paper`` preset (see :mod:`study.identification.conventions`).
    """
    data = load_dataset(directory)
    return (conventions or get_conventions()).blocks(encoder_angles(data.poses), model)


#: Most pose ids one ``--poses`` list may name.
MAX_IDS = 1_000_000


def parse_ids(text: str) -> list[int]:
    """Pose ids from ``"0,3,5-9"`` (ranges inclusive)."""
    ids: list[int] = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        try:
            if "-" in part[1:]:
                first, last = part.split("-", 1) if not part.startswith("-") else (part, part)
                lo, hi = int(first), int(last)
            else:
                lo = hi = int(part)
        except ValueError:
            raise ValueError(f"cannot read pose ids {text!r}: {part!r} is not an id or a range "
                             "like 3-7") from None
        if hi < lo:
            raise ValueError(f"pose id range {part!r} is reversed; write it as {hi}-{lo}")
        if hi - lo + len(ids) > MAX_IDS:
            raise ValueError(f"pose ids {text!r} name more than {MAX_IDS:,} poses; a data set "
                             "that large is not a calibration pool")
        ids.extend(range(lo, hi + 1))
    return ids


def select_rows(frame: pd.DataFrame, ids: list[int], source: str) -> pd.DataFrame:
    """Rows of ``frame`` with these ids, in the given order; unknown ids are an error."""
    index = {int(v): i for i, v in enumerate(frame["id"].to_numpy())}
    missing = [i for i in ids if i not in index]
    if missing:
        raise ValueError(f"pose id(s) {missing[:10]} not in {source}")
    if len(set(ids)) != len(ids):
        raise ValueError(f"pose ids repeat in the list: {ids}")
    return frame.iloc[np.array([index[i] for i in ids])].reset_index(drop=True)
