"""The search options ``select`` takes (``--starts``, ``--time-limit``, ...), checked once."""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from study.cli.common import UsageError

#: Most independent starts of greedy or exchange one command may ask for.
MAX_STARTS = 10_000


def search_options(args: argparse.Namespace) -> dict[str, Any]:
    """The options of ``args.search``; options given to another search are refused.

    Raises
    ------
    UsageError
        An option out of range, or given to a search that does not take it.
    """
    if not 1 <= args.starts <= MAX_STARTS:
        raise UsageError(f"--starts must be between 1 and {MAX_STARTS:,} (each start is a "
                         f"whole search), got {args.starts}")
    if not (np.isfinite(args.max_subsets) and args.max_subsets >= 1):
        raise UsageError(f"--max-subsets must be a finite number >= 1, got {args.max_subsets}")
    if args.starts > 1 and args.search not in ("greedy", "exchange"):
        raise UsageError(f"--starts applies to greedy and exchange, not {args.search}")
    if not args.time_limit > 0:
        raise UsageError(f"--time-limit must be > 0 seconds, got {args.time_limit}")
    if args.node_limit is not None and args.node_limit < 1:
        raise UsageError(f"--node-limit must be >= 1, got {args.node_limit}")
    options: dict[str, Any] = {}
    if args.search == "exhaustive":
        options["max_subsets"] = args.max_subsets
    elif args.search == "exact":
        options.update(time_limit=args.time_limit, node_limit=args.node_limit)
    elif args.search in ("greedy", "exchange") and args.starts > 1:
        options["starts"] = args.starts
    if args.search == "exchange":
        options["start"] = args.start
    return options
