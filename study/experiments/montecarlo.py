"""Monte-Carlo studies: trials over many true robots in a resumable study folder.

What one trial does is in :mod:`study.experiments.trials`; where trials run (this process,
local workers, Dask) in :mod:`study.experiments.runner`.

Resumable: every finished trial is written at once to ``OUT/trials/trial_NNNNNN.json``
(written to a temporary file, then renamed, so a killed process leaves no half trial);
a rerun of the same command skips them. ``OUT/study.json`` records the study's settings;
a folder holding another study is refused, nothing is overwritten. ``trials.csv`` and
``trials.parquet`` are assembled from the trial files in a fixed order (trial, method,
criterion).
"""

from __future__ import annotations

import json
import logging
import os
import tempfile
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict, dataclass, field, is_dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from tqdm.auto import tqdm

from sim.errors import InputError
from sim.outputs import folder_lock, replaced_atomically
from study.experiments.runner import (
    StudySpec,
    probe_scheduler,
    run_in_processes,
    run_on_dask,
)

log = logging.getLogger(__name__)

FORMAT_VERSION = 2            # 2: conventions column and conventions/objective in the spec


class StudyFolderError(InputError):
    """The output folder holds another study's results."""


# --- the study folder -----------------------------------------------------------------

def _settings(spec: StudySpec, seed: int) -> dict[str, Any]:
    if not is_dataclass(spec) or isinstance(spec, type):
        raise TypeError(f"a study spec must be a dataclass instance (its fields are recorded "
                        f"in study.json), got {type(spec).__name__}")
    return {"format": FORMAT_VERSION, "kind": type(spec).__name__, "seed": int(seed),
            "spec": asdict(spec)}


def prepare_folder(out: Path, spec: StudySpec, seed: int) -> None:
    """Create the study folder or check that it holds this very study."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / "study.json"
    settings = _settings(spec, seed)
    if path.exists():
        try:
            existing = json.loads(path.read_text())
        except json.JSONDecodeError:
            raise StudyFolderError(f"{path} is not a study file; choose another --out "
                                   "folder") from None
        if existing != json.loads(json.dumps(settings)):
            raise StudyFolderError(f"{out} holds another study's results (its study.json "
                                   "differs: other scenario, case, seed or settings); choose "
                                   "another --out folder, nothing was overwritten")
        return
    foreign = [p.name for p in out.iterdir() if p.name not in ("trials",)]
    if foreign:
        raise StudyFolderError(f"{out} is not empty and holds no study.json ({foreign[:5]}); "
                               "choose an empty or new --out folder, nothing was overwritten")
    _atomic_write(path, json.dumps(settings, indent=2, sort_keys=True) + "\n")


def _atomic_write(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    with os.fdopen(fd, "w") as handle:
        handle.write(text)
    os.replace(tmp, path)


def _trial_path(out: Path, trial: int) -> Path:
    return out / "trials" / f"trial_{trial:06d}.json"


def finished_trials(out: Path) -> set[int]:
    """Trials whose result file exists and is complete."""
    done: set[int] = set()
    folder = out / "trials"
    if not folder.exists():
        return done
    for path in folder.glob("trial_*.json"):
        try:
            trial = int(path.stem.removeprefix("trial_"))
            rows = json.loads(path.read_text())
        except (OSError, ValueError, UnicodeDecodeError):
            rows, trial = None, -1
        if trial >= 0 and _complete_rows(rows, trial):
            done.add(trial)
        else:
            log.warning("ignoring damaged trial file %s (it will be recomputed)", path)
    return done


#: Every row of a finished trial names these.
ROW_KEYS = ("trial", "trial_seed", "method", "criterion")


def _complete_rows(rows: Any, trial: int) -> bool:
    """Whether ``rows`` are a finished trial's rows.

    A non-empty list of rows of this trial, each with :data:`ROW_KEYS` and the same keys as
    the first.
    """
    if not isinstance(rows, list) or not rows or not all(isinstance(r, dict) for r in rows):
        return False
    keys = set(rows[0])
    return all(set(r) == keys and all(k in r for k in ROW_KEYS) and r["trial"] == trial
               and not isinstance(r["trial"], bool) for r in rows)


def _save_trial(out: Path, trial: int, rows: list[dict[str, Any]]) -> None:
    (out / "trials").mkdir(exist_ok=True)
    _atomic_write(_trial_path(out, trial), json.dumps(rows))


def assemble(out: Path, trials: int) -> pd.DataFrame:
    """Collect trials ``0..trials-1`` into one table in a fixed order; write CSV + Parquet."""
    frames = []
    for trial in range(trials):
        rows = json.loads(_trial_path(out, trial).read_text())
        frames.append(pd.DataFrame(rows))
    table = pd.concat(frames, ignore_index=True)
    method_order = {m: i for i, m in enumerate(dict.fromkeys(table["method"]))}
    keys = ["trial", *(["conventions"] if "conventions" in table.columns else []), "_m",
            "criterion", *(["k"] if "k" in table.columns else [])]
    table = table.assign(_m=table["method"].map(method_order)).sort_values(
        keys, kind="stable").drop(columns="_m").reset_index(drop=True)
    with replaced_atomically(out / "trials.csv") as path:
        table.to_csv(path, index=False, float_format="%.10g")
    with replaced_atomically(out / "trials.parquet") as path:
        table.to_parquet(path, index=False)
    return table


@dataclass
class RunReport:
    """What :func:`run_study` did."""

    table: pd.DataFrame
    computed: list[int] = field(default_factory=list)
    skipped: list[int] = field(default_factory=list)


def run_study(spec: StudySpec, trials: int, seed: int, out: Path | str, workers: int | None = None,
              dask: str | None = None, progress: bool = False,
              stop_after: int | None = None) -> RunReport:
    """Run (or resume) a Monte-Carlo study.

    Parameters
    ----------
    spec : TrialSpec or SweepSpec
        What each trial does (anything with ``check()`` and ``run(trial, seed)``).
    trials : int
        Number of trials (> 0).
    seed : int
        Root seed.
    out : path
        Study folder (see the module docstring).
    workers : int, optional
        Local worker processes (default: all cores; 1 runs in this process).
    dask : str, optional
        Address of a Dask scheduler; trials then run on its workers.
    progress : bool
        Show a progress bar.
    stop_after : int, optional
        Stop after this many newly computed trials (to test interruption).

    Returns
    -------
    RunReport
    """
    if not isinstance(trials, int | np.integer) or trials <= 0:
        raise ValueError(f"trials must be a positive integer, got {trials!r}")
    spec.check()
    client = probe_scheduler(dask) if dask else None    # before anything is written
    try:
        return _run_trials(spec, out, trials, seed, workers, dask, client, progress,
                           stop_after)
    finally:
        if client is not None:
            client.close()


def _run_trials(spec: StudySpec, out: str | Path, trials: int, seed: int,
                workers: int | None, dask: str | None, client: Any, progress: bool,
                stop_after: int | None) -> RunReport:
    """The body of :func:`run_study` (``client``: the connected Dask client, if any)."""
    out = Path(out)
    out.absolute().parent.mkdir(parents=True, exist_ok=True)
    with folder_lock(out):                  # one run writes a study folder at a time
        prepare_folder(out, spec, seed)
        done = finished_trials(out)
        todo = [t for t in range(trials) if t not in done]
        if stop_after is not None:
            todo = todo[:stop_after]
        bar = tqdm(total=len(todo), desc="trials", unit="trial", disable=not progress)
        computed: list[int] = []

        def finish(trial: int, rows: list[dict[str, Any]]) -> None:
            _save_trial(out, trial, rows)
            computed.append(trial)
            bar.update(1)

        try:
            if dask:
                run_on_dask(spec, todo, seed, dask, finish, client)
            elif (workers or os.cpu_count() or 1) <= 1 or len(todo) <= 1:
                for t in todo:
                    finish(t, spec.run(t, seed))
            else:
                try:
                    run_in_processes(spec, todo, seed, workers or os.cpu_count() or 1, finish)
                except BrokenProcessPool:
                    raise RuntimeError(f"a worker process died (killed, or out of memory); "
                                       f"{len(computed)} finished trial(s) are kept in {out}; run "
                                       "the same command again to resume") from None
        finally:
            bar.close()
        missing = set(range(trials)) - finished_trials(out)
        if missing:
            return RunReport(pd.DataFrame(), computed, sorted(done))
        return RunReport(assemble(out, trials), computed, sorted(done))
