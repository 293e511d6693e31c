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
                                   "stable-baselines3 defaults on the CPU and save the model "
                                   "(rl extra); or --algo cem: a linear candidate score "
                                   "fitted on true accuracy by the cross-entropy method "
                                   "(PoseSelection-v1, no extra; --steps is its budget). "
                                   "Evaluate with env-eval --policy FILE.zip|FILE.json.")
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
    p.add_argument("--population", type=int, default=16,
                   help="cem: weight vectors per round (default: %(default)s)")
    p.add_argument("--elite", type=int, default=4,
                   help="cem: the best that refit the Gaussian (default: %(default)s)")
    p.add_argument("--episodes", type=int, default=60,
                   help="cem: training pools per round, shared by the population "
                        "(default: %(default)s)")
    p.add_argument("--out", required=True,
                   help="model file to write (.zip; .json for --algo cem)")
    add_force(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Train and save."""
    from sim.outputs import output_file
    from study.env.training import train

    if args.algo == "cem":
        return _run_cem(args)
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


def _run_cem(args: argparse.Namespace) -> int:
    """Fit the linear candidate score by CEM within ``--steps`` environment steps."""
    from sim.outputs import output_file
    from study.env.linear_policy import train_cem

    if not args.out.endswith(".json"):
        raise UsageError(f"--out {args.out!r} must end in .json (a linear-score policy)")
    if args.env != "posecal/PoseSelection-v1":
        raise UsageError(f"--algo cem learns PoseSelection-v1's candidate scores; {args.env} "
                         "has none (use --env posecal/PoseSelection-v1)")
    for name in ("population", "elite", "episodes", "steps"):
        if getattr(args, name) < 1:
            raise UsageError(f"--{name} must be a positive integer, got {getattr(args, name)}")
    if args.elite > args.population:
        raise UsageError(f"--elite {args.elite} must be at most --population {args.population}")
    k = args.k if args.k is not None else 6
    per_round = (args.population + 1) * args.episodes * k      # + the refitted mean's
    rounds = args.steps // per_round
    if rounds < 1:
        raise UsageError(f"--steps {args.steps:,} is less than one cem round ({per_round:,} "
                         "steps: (population + 1) x episodes x k); raise --steps")
    kwargs = {"scenario": args.scenario, "criterion": args.criterion, "pool_size": args.pool,
              **({"k": args.k} if args.k is not None else {})}
    t0 = time.perf_counter()
    policy = train_cem(args.env, rounds, args.seed, args.population, args.elite,
                       args.episodes, progress=True, **kwargs)
    with output_file(args.out, args.force) as staging:
        policy.save(staging)
    last = policy.settings["curve"][-1]["mean_policy"]
    print(f"cem: {rounds} rounds of {args.population} x {args.episodes} episodes on {args.env} "
          f"in {time.perf_counter() - t0:.0f} s (last round's mean policy {last:.4f} mm); "
          f"wrote {args.out}")
    print(f"evaluate: python -m study env-eval --env {args.env} --policy exchange --policy "
          f"{args.out} --episodes 200 --seed 10000")
    return 0
