"""``python -m study reproduce``.

Run the paper's study on the simulated robot and write the report.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from sim.parameters import DEFAULT_MODEL, MODELS
from study.cli.common import (
    Subparsers,
    add_force,
    add_objective_argument,
    convention_options,
    one_convention,
)


def add_parser(sub: Subparsers) -> None:
    """Register the command's parser on the subparsers ``sub``."""
    from study.choices import PAPER_OBJECTIVE
    from study.cli.common import add_convention_arguments

    p = sub.add_parser("reproduce", help="the paper's whole study on the simulated robot "
                                         "(the main job)",
                       description="Regenerate the paper's Tables 1-15 on a simulated robot, "
                                   "plus recovery, true accuracy, stronger searches, bounds "
                                   "and figures, into OUT/report.md.")
    p.add_argument("--scenario", default="paper", help="clean|paper (default: %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="root seed (default: %(default)s)")
    p.add_argument("--out", default="results", help="output folder (default: %(default)s)")
    add_convention_arguments(p)
    add_objective_argument(p, PAPER_OBJECTIVE)
    p.add_argument("--model", choices=sorted(MODELS), default=DEFAULT_MODEL,
                   help="calibration model (default: %(default)s)")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--robots", type=int, default=None,
                   help="population: the paper's protocol on robots SEED+1 .. SEED+N, the "
                        "headline's distributions (default: 100; 0 skips it)")
    p.add_argument("--workers", type=int, default=None,
                   help="local processes for the population (default: all cores)")
    p.add_argument("--dask", metavar="ADDRESS",
                   help="run the population on a Dask scheduler, e.g. tcp://127.0.0.1:8786")
    p.add_argument("--no-spread", action="store_true",
                   help="the same as --robots 0 (kept for earlier scripts)")
    add_force(p)
    p.set_defaults(func=run)


def _earlier_report(folder: Path) -> bool:
    """A results folder written by ``reproduce`` before output markers existed."""
    try:
        summary = json.loads((folder / "summary.json").read_text())
        head = (folder / "report.md").read_text()[:40]
    except (OSError, ValueError):
        return False
    return (isinstance(summary, dict) and "calibration_full_pool_case_a" in summary
            and head.startswith("# Pose selection study"))


def run(args: argparse.Namespace) -> int:
    """Run the paper's study on the simulated robot and write the report."""
    import os
    import time

    from sim.outputs import output_folder
    from sim.scenarios import get_scenario
    from study.cli.common import UsageError, from_arguments
    from study.experiments import paper_values
    from study.experiments.population import DEFAULT_ROBOTS, PopulationSpec, run_population
    from study.experiments.protocol import ProtocolConfig, run_protocol
    from study.reporting.report import write_report

    get_scenario(args.scenario)
    conv = one_convention(from_arguments(args))
    robots = DEFAULT_ROBOTS if args.robots is None else args.robots
    if args.no_spread:
        if args.robots not in (None, 0):
            raise UsageError("--no-spread contradicts --robots N; give one of them")
        robots = 0
    if robots < 0 or robots > 100_000:
        raise UsageError(f"--robots must be between 0 and 100,000, got {robots}")
    if args.dask:
        from study.experiments.runner import probe_scheduler

        probe_scheduler(args.dask).close()     # the spread connects again when it runs
    t0 = time.perf_counter()
    config = ProtocolConfig(scenario=args.scenario, seed=args.seed, conventions=conv,
                            model=args.model, objective=args.objective)
    command = (f"python -m study reproduce --scenario {args.scenario} --seed {args.seed} "
               f"--model {args.model} --objective {args.objective} "
               + convention_options(conv))
    command += f" --robots {robots}"
    inputs = {"command": command, "figures": not args.no_figures}
    with output_folder(args.out, "reproduce", inputs, args.force,
                       recognise=_earlier_report) as staging:
        study = run_protocol(config, progress=True)
        rows = None
        if robots:
            t1 = time.perf_counter()
            spec = PopulationSpec(args.scenario, conv, args.model, args.objective)
            rows = run_population(spec, robots, args.seed, args.workers or os.cpu_count() or 1,
                                  args.dask, progress=True)
            study.seconds["population"] = time.perf_counter() - t1
        info = write_report(study, staging, command, population=rows,
                            figures=not args.no_figures, render=not args.no_figures)
    total = time.perf_counter() - t0
    a = info.get("calibration_full_pool_case_a", {})
    print(f"study written to {args.out}/report.md ({args.scenario} scenario, seed {args.seed}; "
          f"{conv.describe()}; objective {args.objective})")
    if a:
        t, r = a["translation_mm"], a["rotation_deg"]
        print(f"  case A, full set of 20: translation {t['initial']:.2f} / {t['final']:.2f} / "
              f"{t['verification']:.2f} mm, rotation {r['initial']:.2f} / {r['final']:.2f} / "
              f"{r['verification']:.2f} deg (initial / final / verification)")
        print(f"  paper {paper_values.full_set_text()}")
    full, paper = info["indices_full_pool"], info["paper_indices_full_pool"]
    for key in paper:
        print(f"  {key.replace('_', ' ')} full-pool index / paper: " + ", ".join(
            f"{c} {full[key][c] / paper[key][c]:.2f}" for c in full[key]))
    v = info["calibration_vs_paper"]
    print(f"  all {v['n']} calibration numbers vs paper: median ratio {v['median_ratio']:.2f}, "
          f"{100 * v['within_30_percent']:.0f} % within 30 %")
    pop = info.get("population")
    if pop:
        print(f"  population of {pop['n_robots']} robots (seeds {pop['seeds'][0]}-"
              f"{pop['seeds'][1]}): Table 8 median (paper's percentile) " + ", ".join(
                  f"{k.replace('_', ' ')} {v['median']:.2f} ({v['paper_percentile']:.0f} %)"
                  for k, v in pop["table8"].items()))
        st = pop["stat108"]
        print(f"  108-number median ratio per robot: median {st['median_of_medians']:.2f}, "
              f"range {st['min']:.2f}-{st['max']:.2f}")
    if "elimination_equals_exhaustive" in info:
        print(f"  elimination = exhaustive: {info['elimination_equals_exhaustive']}")
    print("  time per part: " + ", ".join(f"{k} {v:.2f} s" for k, v in study.seconds.items()))
    print(f"  total {total:.1f} s")
    return 0
