"""``python -m study montecarlo``: run (or resume) a Monte-Carlo study and summarise it."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from study.cli.common import (
    Subparsers,
    UsageError,
    add_objective_argument,
)
from study.cli.robot_args import add_robot_arguments, robot_from_args


def add_parser(sub: Subparsers) -> None:
    """Register the command's parser on the subparsers ``sub``."""
    from study.choices import CASES, DEFAULT_OBJECTIVE
    from study.cli.common import add_convention_arguments

    p = sub.add_parser("montecarlo", help="repeat the protocol over many robots, with "
                                          "statistics (parallel, Dask, resumable)",
                       description="Monte-Carlo study: every trial its own true robot, pool, "
                                   "noise and random baseline from SeedSequence(S).spawn(N); "
                                   "resumable; writes OUT/trials.csv, trials.parquet and "
                                   "summary.md.")
    p.add_argument("--case", default=None, choices=sorted(CASES),
                   help="k of pool, for any robot (default: 15of20; with --robot: the "
                        "serial default of --pool and -k)")
    p.add_argument("--scenario", default=None,
                   help="clean|paper (default: paper; clean with --robot)")
    p.add_argument("--trials", type=int, required=True, help="number of trials")
    p.add_argument("--seed", type=int, default=0, help="root seed")
    p.add_argument("--replicate", type=int, metavar="SEED2", default=None,
                   help="also run an independent replication with root seed SEED2 (into "
                        "OUT/replication-SEED2) and mark which verdicts held in both")
    p.add_argument("--workers", type=int, default=None,
                   help="local worker processes (default: all cores)")
    p.add_argument("--dask", metavar="ADDRESS", help="run on a Dask scheduler, e.g. "
                                                     "tcp://127.0.0.1:8786")
    p.add_argument("--searches", default=None,
                   help="comma-separated searches (default elimination,random and, for "
                        "15of20, exhaustive)")
    p.add_argument("--criteria", default=None,
                   help="comma-separated criteria of the selection trials: O1..O5, IA and "
                        "GA (the predicted mean and worst pose error over the poses true "
                        "accuracy is scored on; GA by elimination, random, exchange); "
                        "default: O1,O2,O3,O4,O5")
    add_convention_arguments(p, several=True)
    add_objective_argument(p, DEFAULT_OBJECTIVE)
    p.add_argument("--k-sweep", action="store_true",
                   help="true accuracy against k for random selection and each criterion")
    p.add_argument("--sweep-pool", type=int, default=200, help="pool of the k-sweep")
    p.add_argument("--sweep-ks", type=int, nargs="+", default=None,
                   help="k values (default: 4 5 6 8 10 15 20 30 50 75 100; with --robot "
                        "those from the fewest poses that identify the robot's base set up "
                        "to the pool)")
    p.add_argument("--pool", type=int, default=None,
                   help="pool size (overrides --case; default for --robot: 100)")
    p.add_argument("-k", "--k", type=int, default=None, dest="k",
                   help="poses chosen (overrides --case; default for --robot: 20)")
    p.add_argument("--out", required=True, help="study folder (resumed if it exists)")
    add_robot_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run (or resume) a Monte-Carlo study and summarise it."""
    from sim.outputs import replaced_atomically
    from study.experiments.montecarlo import run_study
    if args.replicate is not None and (args.replicate == args.seed or args.replicate < 0
                                       or args.k_sweep):
        raise UsageError(f"--replicate needs another root seed >= 0 than --seed {args.seed} "
                         "(and no --k-sweep), got "
                         f"{args.replicate}")
    from study.cli.common import from_arguments
    from study.experiments.statistics import sweep_summary
    from study.experiments.trials import (
        CASES,
        SWEEP_KS,
        SweepSpec,
        TrialSpec,
        default_sweep_ks,
    )
    from study.experiments.worlds import ROBOT_DEFAULTS, RobotSpec
    from study.reporting.montecarlo_report import (
        sweep_plot,
        write_summary,
        write_sweep_summary,
    )

    out = Path(args.out)
    for name in ("k", "pool"):
        value = getattr(args, name)
        if value is not None and value < 1:
            raise UsageError(f"--{name} must be a positive integer, got {value}")
    conventions = tuple(from_arguments(args))
    robot = None
    defaults: dict[str, Any] = {}
    if args.robot:                                  # a serial robot: its own defaults
        chain = robot_from_args(args).chain           # resolves an example name
        robot = RobotSpec(robot=str(Path(args.robot).resolve()), base=args.base,
                          tool=args.tool, measure=args.measure,
                          tool_offset=tuple(args.tool_offset) if args.tool_offset else None)
        defaults = {"verification": ROBOT_DEFAULTS["verification"]}
    if args.scenario is None:
        args.scenario = ROBOT_DEFAULTS["scenario"] if robot else "paper"
    label = (args.scenario if robot is None else
             f"{chain.name} ({args.measure} measurements), {args.scenario}")
    spec: SweepSpec | TrialSpec
    if args.k_sweep:
        if args.criteria is not None:
            raise UsageError("--criteria applies to the selection trials, not --k-sweep")
        minimum = robot.minimum_k() if robot is not None else SWEEP_KS[0]
        try:
            ks = (tuple(args.sweep_ks) if args.sweep_ks is not None
                  else default_sweep_ks(args.sweep_pool, minimum))
        except ValueError as exc:
            raise UsageError(str(exc)) from None
        spec = SweepSpec(scenario=args.scenario, pool=args.sweep_pool, ks=ks,
                         conventions=conventions, objective=args.objective, robot=robot,
                         **defaults)
    else:
        if args.case is not None:                   # the case means its pool and k
            pool, k = CASES[args.case]
        elif robot is not None:
            pool, k = ROBOT_DEFAULTS["pool"], ROBOT_DEFAULTS["k"]
        else:
            pool, k = CASES["15of20"]
        pool = pool if args.pool is None else args.pool
        k = k if args.k is None else args.k
        text = args.searches if args.searches is not None else (
            ",".join(ROBOT_DEFAULTS["searches"]) if robot is not None
            else "elimination,random,exhaustive" if pool <= 20 else "elimination,random")
        searches = tuple(s.strip() for s in text.split(","))
        if not all(searches):
            raise UsageError(f"--searches {text!r} has an empty name; give a comma-separated "
                             "list such as elimination,random")
        criteria = _criteria_of(args.criteria)
        spec = TrialSpec(scenario=args.scenario, pool=pool, k=k, searches=searches,
                         conventions=conventions, objective=args.objective, robot=robot,
                         criteria=criteria, **defaults)
    report = run_study(spec, args.trials, args.seed, out, args.workers, args.dask,
                       progress=True)
    command = " ".join(["python -m study montecarlo", *sys.argv[2:]]) if sys.argv[1:2] == [
        "montecarlo"] else "python -m study montecarlo ..."
    print(f"{len(report.computed)} trials computed, {len(report.skipped)} already done; "
          f"tables in {out}/trials.csv and {out}/trials.parquet")
    if args.k_sweep:
        summary = sweep_summary(report.table, args.seed)
        with replaced_atomically(out / "sweep.csv") as path:
            summary.to_csv(path, index=False, float_format="%.6g")
        sweep_plot(summary, out / "sweep.png")
        write_sweep_summary(out, summary, label, args.trials, command, conventions,
                            args.objective)
        print(summary.pivot_table(index="k", columns=["conventions", "method", "criterion"],
                                  values="mean").to_markdown(floatfmt=".3f"))
    else:
        from study.experiments.statistics import robustness_table

        answer = write_summary(out, report.table, label, command, args.seed,
                               conventions, args.objective)
        print(answer.to_markdown(index=False, floatfmt=".4g"))
        print()
        print(robustness_table(answer).to_markdown(index=False))
        if args.replicate is not None:
            _replicate(args, spec, out, label, command, conventions, answer, report.table)
    print(f"summary: {out}/summary.md")
    return 0


def _replicate(args: argparse.Namespace, spec: Any, out: Path, label: str, command: str,
               conventions: tuple, answer: Any, first_table: Any) -> None:
    """Run the independent replication and write ``replication.csv`` / ``replication.md``."""
    from sim.outputs import replaced_atomically
    from study.experiments.montecarlo import run_study
    from study.experiments.statistics import replication_table, versus_table
    from study.reporting.montecarlo_report import VERSUS, worst_answer, write_summary

    folder = out / f"replication-{args.replicate}"
    report = run_study(spec, args.trials, args.replicate, folder, args.workers, args.dask,
                       progress=True)
    second = write_summary(folder, report.table, label, f"{command} (replication, seed "
                           f"{args.replicate})", args.replicate, conventions,
                           args.objective)
    both = replication_table(answer, second)
    with replaced_atomically(out / "replication.csv") as path:
        both.to_csv(path, index=False, float_format="%.6g")
    held = int((both["replicated"] == "yes").sum())
    text = (f"# Replication: seeds {args.seed} and {args.replicate}, {args.trials} trials "
            f"each\n\nCommand: `{command}`\n\n{held} of {len(both)} rows give the same "
            "significant verdict in both independent runs (`yes`); `null in both`: neither "
            "run finds a difference.\n\n"
            + both.to_markdown(index=False, floatfmt=".4g") + "\n")
    worst = (worst_answer(first_table, label, args.seed),
             worst_answer(report.table, label, args.replicate))
    if not worst[0].empty:
        both_worst = replication_table(*worst)
        with replaced_atomically(out / "replication_worst.csv") as path:
            both_worst.to_csv(path, index=False, float_format="%.6g")
        text += ("\n## Against random on the true worst pose error (`replication_worst.csv`)"
                 "\n\n" + both_worst.to_markdown(index=False, floatfmt=".4g") + "\n")
    for reference, metric in VERSUS:
        versus = (versus_table(first_table, reference, metric),
                  versus_table(report.table, reference, metric))
        if versus[0].empty:
            continue
        both_versus = replication_table(*versus)
        name = f"replication_versus_{reference}.csv"
        with replaced_atomically(out / name) as path:
            both_versus.to_csv(path, index=False, float_format="%.6g")
        text += (f"\n## {reference} against each criterion, {metric} (`{name}`)\n\n"
                 f"`yes`: the same significant verdict ({reference} better or worse) in both "
                 "runs.\n\n" + both_versus.to_markdown(index=False, floatfmt=".4g") + "\n")
    with replaced_atomically(out / "replication.md") as path:
        path.write_text(text)
    print()
    print(f"replication (seed {args.replicate}): {held} of {len(both)} significant verdicts "
          "held in both")
    print(both.to_markdown(index=False, floatfmt=".4g"))


def _criteria_of(text: str | None) -> tuple[str, ...]:
    """``--criteria`` as names (upper case), or the five indices; a one-line error."""
    from study.choices import ACCURACY_CRITERIA, CRITERIA, WORST_CASE_CRITERIA

    if text is None:
        return CRITERIA
    names = tuple(c.strip().upper() for c in text.split(","))
    known = (*CRITERIA, *ACCURACY_CRITERIA, *WORST_CASE_CRITERIA)
    bad = [c for c in names if c not in known]
    if bad or len(set(names)) != len(names):
        raise UsageError(f"--criteria {text!r}: give distinct names of {', '.join(known)}, "
                         "comma-separated")
    return names
