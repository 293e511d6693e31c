"""Pose selection on per-pose Jacobian blocks of any robot.

The paper's searches (elimination, random, exhaustive), stronger ones (greedy, exchange) and
a certified bound.

Use :func:`select` for one search, or the search functions directly with a :class:`Problem`.
"""

from __future__ import annotations

from study.selection.core import Problem, SelectionResult, check_blocks
from study.selection.elimination import elimination
from study.selection.exact import exact
from study.selection.exchange import exchange
from study.selection.exhaustive import exhaustive, exhaustive_all
from study.selection.greedy import greedy
from study.selection.multistart import multi_start
from study.selection.random_search import random_search, random_subsets
from study.selection.relaxation import BOUNDED_CRITERIA, relaxation_bound
from study.selection.search import SEARCHES, check_search, run_search, select

__all__ = [
    "BOUNDED_CRITERIA",
    "SEARCHES",
    "Problem",
    "SelectionResult",
    "check_blocks",
    "check_search",
    "elimination",
    "exact",
    "exchange",
    "exhaustive",
    "exhaustive_all",
    "greedy",
    "multi_start",
    "random_search",
    "random_subsets",
    "relaxation_bound",
    "run_search",
    "select",
]
