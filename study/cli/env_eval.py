"""``python -m study env-eval``: policies compared on the same episodes of a gym env."""

from __future__ import annotations

import argparse

import numpy as np

from study.cli.common import (
    ENV_IDS,
    Subparsers,
    UsageError,
    one_convention,
    print_json,
)
from study.cli.robot_args import add_robot_arguments, robot_from_args


def add_parser(sub: Subparsers) -> None:
    """Register the command's parser on the subparsers ``sub``."""
    from study.choices import ACCURACY_CRITERIA, CRITERIA
    from study.cli.common import add_convention_arguments

    p = sub.add_parser("env-eval", help="compare policies in a gym env on the same episodes",
                       description="Play an environment with baseline policies (random, "
                                   "greedy, exchange) or a saved stable-baselines3 model; "
                                   "episode i is reset(seed=S+i) for every policy; true "
                                   "accuracy scored at the end of each episode. Saved "
                                   "continuous-action models (PPO, SAC on ActivePose) are "
                                   "evaluated stochastically (actions sampled), discrete "
                                   "ones deterministically; the policy's name says which.")
    p.add_argument("--env", default="posecal/PoseSelection-v1", choices=ENV_IDS,
                   help="environment id (default: %(default)s)")
    p.add_argument("--policy", action="append", default=None, metavar="NAME|FILE.zip",
                   help="random, greedy, observed-gain (PoseSelection-v1: the argmax of "
                        "the observed criterion_gain), exchange or a model file; repeat for "
                        "several "
                        "(default: random and greedy)")
    p.add_argument("--episodes", type=int, default=10, help="episodes per policy")
    p.add_argument("--seed", type=int, default=0, help="first episode seed")
    p.add_argument("--pool", type=int, default=20,
                   help="candidates per episode (PoseSelection)")
    p.add_argument("-k", type=int, default=None,
                   help="poses to measure (default: the environment's, 15 for v0, 6 for v1)")
    p.add_argument("--scenario", default="clean", help="clean|paper")
    p.add_argument("--criterion", default="O1", type=str.upper,
                   choices=[*CRITERIA, *ACCURACY_CRITERIA],
                   help="the environment's criterion; IA (the v1 envs): the predicted "
                        "mean pose error over the workspace (default: %(default)s)")
    add_convention_arguments(p)
    p.add_argument("--optimum-time-limit", type=float, default=10.0, metavar="S",
                   help="PoseSelection envs: seconds of exact search per episode for the best "
                        "achievable final index, against which each policy's regret is "
                        "given (default: %(default)g; 0 skips it)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    add_robot_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Compare policies on the same episodes of one environment."""
    from study.cli.common import from_arguments
    from study.env.policies import evaluate

    conv = one_convention(from_arguments(args))
    policies = args.policy or ["random", "greedy"]
    active = "ActivePose" in args.env
    if active and "exchange" in policies:
        raise UsageError("--policy exchange needs a candidate pool; the ActivePose envs "
                         "choose continuous joint angles (use random, greedy or FILE.zip)")
    if args.env != "posecal/PoseSelection-v1" and "observed-gain" in policies:
        raise UsageError("--policy observed-gain reads PoseSelection-v1's criterion_gain "
                         "observation; use --env posecal/PoseSelection-v1")
    if args.env == "posecal/ActivePose-v0" and "greedy" in policies:
        raise UsageError("--policy greedy needs ActivePose-v1's probe poses; use "
                         "--env posecal/ActivePose-v1")
    if args.criterion == "IA":
        from study.cli.common import refuse_conventions

        refuse_conventions(args, "--criterion IA does not depend on the index conventions")
        if not args.env.endswith("-v1"):
            raise UsageError(f"--criterion IA is built into the v1 envs, not {args.env}: use "
                             "posecal/PoseSelection-v1 or posecal/ActivePose-v1")
    kwargs = {"scenario": args.scenario, "criterion": args.criterion, "conventions": conv,
              **({} if active else {"pool_size": args.pool}),
              **({"k": args.k} if args.k is not None else {})}
    if args.robot:
        if not args.env.endswith("-v1"):
            raise UsageError(f"--robot plays the v1 envs (their robot= kwarg), not {args.env}:"
                             " use posecal/PoseSelection-v1 or posecal/ActivePose-v1")
        robot = robot_from_args(args)
        kwargs.update(robot=robot.chain.source, base=args.base, tool=args.tool,
                      measure=args.measure, tool_offset=args.tool_offset)
    if not (np.isfinite(args.optimum_time_limit) and args.optimum_time_limit >= 0):
        raise UsageError(f"--optimum-time-limit must be >= 0 seconds, got "
                         f"{args.optimum_time_limit}")
    limit = None if active or args.optimum_time_limit == 0 else args.optimum_time_limit
    result = evaluate(args.env, policies, args.episodes, args.seed, limit, **kwargs)
    if args.json:
        print_json(result)
        return 0
    pool = "continuous poses" if active else f"{args.pool} candidates"
    print(f"{args.env}, {pool}, {args.scenario} scenario, criterion "
          f"{args.criterion}, {args.episodes} episodes (seeds {args.seed}.."
          f"{args.seed + args.episodes - 1}, the same for every policy); {conv.describe()}")
    best = result.get("optimum")
    if best is not None:
        values = np.array(best["per_episode"]["value"], dtype=float)
        print(f"optimum of the final index: mean {np.nanmean(values):.4g} "
              f"({100 * best['proved_share']:.0f} % of episodes proved by "
              f"{'/'.join(best['search'])}, {best['time_limit_s']:g} s each)")
    regret_head = " regret (share of optimum) |" if best is not None else ""
    print("| policy | final index (mean +- SD) | true accuracy (mm) | true accuracy (deg) | "
          "return | success |" + regret_head)
    print("|---|---|---|---|---|---|" + ("---|" if best is not None else ""))
    for name, v in result["policies"].items():
        regret = (f" {v['regret_mean']:.4g} ({100 * v['regret_share_mean']:.2g} %) |"
                  if best is not None else "")
        print(f"| {name} | {v['index_mean']:.4g} +- {v['index_std']:.2g} | "
              f"{v['true_translation_mm_mean']:.4g} | {v['true_rotation_deg_mean']:.4g} | "
              f"{v['return_mean']:.4g} | {100 * v['success_rate']:.0f} % |" + regret)
    return 0
