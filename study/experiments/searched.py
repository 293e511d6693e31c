"""The searches of one Monte-Carlo trial's selection problem, run in the trial's order."""

from __future__ import annotations

from typing import Any

import numpy as np


def searched(pc: Any, k: int, searches: tuple[str, ...], rng: np.random.Generator,
              iterations: int, exhaustive: Any) -> dict[str, Any]:
    """Each search's result on one problem, in the order given.

    Exchange starts from elimination's subset (run for it if not among ``searches``);
    ``exhaustive`` is the result of an exhaustive pass already made (one pass serves every
    criterion), used as given.
    """
    from study.selection import run_search

    results: dict[str, Any] = {}
    for search in searches:
        if search == "exhaustive":          # one pass served every criterion
            assert exhaustive is not None
            results[search] = exhaustive
            continue
        options: dict[str, Any] = {}
        if search == "exchange":            # from elimination's subset
            options["start"] = (results["elimination"] if "elimination" in results
                                else run_search(pc, k, "elimination")).selected
        results[search] = run_search(pc, k, search, rng=rng, iterations=iterations, **options)
    return results


def task_searched(criterion: str, design: Any, k: int, searches: tuple[str, ...],
                  seq: np.random.SeedSequence, iterations: int) -> dict[str, Any]:
    """Each search's result by a task-space criterion (``"IA"`` or ``"GA"``) on IA's design.

    Both start a fresh Generator of ``seq`` (the same random draws as the indices'); IA is
    O5 (gram) of the design's blocks, GA
    :func:`study.selection.worst_case_search.select_worst_case`.
    """
    from study.selection import Problem, exhaustive_all
    from study.selection.worst_case_search import select_worst_case

    if criterion == "GA":
        return {search: select_worst_case(design, k, search, rng=np.random.default_rng(seq),
                                          iterations=iterations, with_bound=False)
                for search in searches}
    pc = Problem(design.blocks, "O5", "gram")
    return searched(pc, k, searches, np.random.default_rng(seq), iterations,
                    exhaustive_all(pc, k, ("O5",))["O5"] if "exhaustive" in searches else None)
