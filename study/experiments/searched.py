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
