"""``python -m study env-eval``.

Compare the baseline policies of PoseSelection-v0 on the same episodes.
"""

from __future__ import annotations

import argparse

from study.cli.common import (
    Subparsers,
    one_convention,
)


def add_parser(sub: Subparsers) -> None:
    """Register the command's parser on the subparsers ``sub``."""
    from study.identification.conventions import add_arguments as add_convention_arguments
    from study.identification.indices import CRITERIA

    p = sub.add_parser("env-eval", help="compare random and greedy policies in the gym env",
                       description="Play PoseSelection-v0 (accuracy reward mode) with the "
                                   "random and greedy-by-index policies on the same episodes.")
    p.add_argument("--episodes", type=int, default=10, help="episodes per policy")
    p.add_argument("--seed", type=int, default=0, help="first episode seed")
    p.add_argument("--pool", type=int, default=20, help="candidates per episode")
    p.add_argument("-k", type=int, default=15, help="poses to measure")
    p.add_argument("--scenario", default="clean", help="clean|paper")
    p.add_argument("--criterion", default="O1", type=str.upper, choices=CRITERIA,
                   help="index of the greedy policy (default: %(default)s)")
    add_convention_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Compare the baseline policies of PoseSelection-v0 on the same episodes."""
    from study.env.policies import evaluate_policies
    from study.identification.conventions import from_arguments

    conv = one_convention(from_arguments(args))
    table = evaluate_policies(args.episodes, args.seed, pool_size=args.pool, k=args.k,
                              scenario=args.scenario, criterion=args.criterion,
                              conventions=conv)
    print(f"PoseSelection-v0, {args.k} of {args.pool} candidates, {args.scenario} scenario, "
          f"criterion {args.criterion}, {args.episodes} episodes (same seeds per policy); "
          f"{conv.describe()}")
    print(table.to_markdown(index=False, floatfmt=".4g"))
    return 0
