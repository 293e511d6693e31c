"""``python -m study env-train``: train an agent on a posecal environment (``rl`` extra)."""

from __future__ import annotations

import argparse
import time

from study.cli.common import ENV_IDS, Subparsers, UsageError, add_force


def add_parser(sub: Subparsers) -> None:
    """Register the command's parser on the subparsers ``sub``."""
    from study.choices import ALGORITHMS, CRITERIA

    p = sub.add_parser("env-train", help="train an agent on a gym env (optional rl extra)",
                       description="Train MaskablePPO (discrete envs), PPO or SAC with "
                                   "stable-baselines3 defaults on the CPU and save the model; "
                                   "evaluate it with env-eval --policy FILE.zip.")
    p.add_argument("--env", default="posecal/PoseSelection-v1", choices=ENV_IDS,
                   help="environment id (default: %(default)s)")
    p.add_argument("--algo", default="maskable-ppo", choices=ALGORITHMS,
                   help="algorithm (default: %(default)s)")
    p.add_argument("--steps", type=int, default=100_000, help="environment steps")
    p.add_argument("--seed", type=int, default=0, help="seed of the agent and the envs")
    p.add_argument("--pool", type=int, default=20, help="candidates per episode (discrete)")
    p.add_argument("-k", type=int, default=None, help="poses per episode (env default)")
    p.add_argument("--scenario", default="clean", help="clean|paper")
    p.add_argument("--criterion", default="O1", type=str.upper, choices=CRITERIA,
                   help="the environment's criterion (default: %(default)s)")
    p.add_argument("--net", default="mlp", choices=("mlp", "candidate"),
                   help="policy network: SB3's MLP, or one scorer shared by every candidate "
                        "(PoseSelection-v1, maskable-ppo); default: %(default)s")
    p.add_argument("--reward-baseline", choices=("none", "mean"), default=None,
                   help="PoseSelection-v1: subtract the available candidates' mean gain")
    p.add_argument("--out", required=True, help="model file to write (.zip)")
    add_force(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Train and save."""
    from sim.outputs import output_file
    from study.env.training import train

    if not args.out.endswith(".zip"):
        raise UsageError(f"--out {args.out!r} must end in .zip (the model file format)")
    kwargs = {"scenario": args.scenario, "criterion": args.criterion,
              **({"k": args.k} if args.k is not None else {}),
              **({"pool_size": args.pool} if "PoseSelection" in args.env else {}),
              **({"reward_baseline": args.reward_baseline} if args.reward_baseline else {})}
    t0 = time.perf_counter()
    with output_file(args.out, args.force) as staging:
        train(args.env, args.algo, args.steps, args.seed, staging, progress=True,
              network=args.net, **kwargs)
    print(f"{args.algo} trained {args.steps:,} steps on {args.env} in "
          f"{time.perf_counter() - t0:.0f} s; wrote {args.out}")
    print(f"evaluate: python -m study env-eval --env {args.env} --policy random "
          f"--policy greedy --policy {args.out} --episodes 100 --seed 10000")
    return 0
