"""Command line: ``python -m study COMMAND ...``. Only this module prints."""

from __future__ import annotations

import os

# headless rendering; must be chosen before MuJoCo is first imported
os.environ.setdefault("MUJOCO_GL", "egl")

import argparse
import json
import logging
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from sim.errors import InputError, PosecalError
from sim.parameters import DEFAULT_MODEL, MODELS, Parameters, get_model
from study.identification.conventions import Conventions


class UsageError(InputError):
    """A problem with the user's command line; reported as one line, exit status 2."""


def _model_table(model_name: str) -> pd.DataFrame:
    m = get_model(model_name)
    nominal = Parameters.nominal()
    return pd.DataFrame({
        "name": m.parameter_names,
        "unit": [s.unit for s in m.specs],
        "nominal": [round(nominal[s.name] * s.display_factor, 6) for s in m.specs],
        "group": [s.group for s in m.specs],
        "meaning": [s.description for s in m.specs],
    })


def cmd_model(args: argparse.Namespace) -> int:
    """Print the parameter table and the identifiability result of a calibration model."""
    from study.identification.identifiability import analyse

    report = analyse(args.model, n_poses=args.poses, seed=args.seed)
    table = _model_table(args.model)
    if args.json:
        out = {
            "model": report.model.name,
            "n_parameters": report.model.n_parameters,
            "rank": report.rank,
            "full_column_rank": report.full_column_rank,
            "identifiable_full": report.identifiable_full,
            "n_chain_parameters": len(Parameters.nominal().vector),
            "n_poses": report.n_poses,
            "identifiable_set": list(report.identifiable_set),
            "dropped": [{"name": d.name, "equivalent_to": d.combination}
                        for d in report.dropped],
            "parameters": table[["name", "unit", "nominal"]].to_dict(orient="records"),
        }
        print(json.dumps(out, indent=2))
        return 0
    m = report.model
    print(f"Calibration model '{m.name}': {m.description}")
    print(f"{m.n_parameters} parameters (lengths in mm, angles in deg; internal units mm, rad)\n")
    print(table.to_markdown(index=False))
    sv = report.model_singular_values
    print(f"\nIdentifiability over {report.n_poses} random poses in the joint ranges "
          "(stacked Jacobian at nominal, unit-norm columns):")
    print(f"  rank of '{m.name}': {report.rank} of {m.n_parameters} "
          f"({'full column rank' if report.full_column_rank else 'RANK DEFICIENT'}); "
          f"condition number {sv[0] / sv[-1]:.3g}")
    print(f"  rank of the over-parameterised chain: {report.identifiable_full} of "
          f"{len(Parameters.nominal().vector)}")
    print("  dropped by the preference-order QR (and what reproduces their column):")
    for d in report.dropped:
        combo = ", ".join(f"{v:+.3f}*{k}" for k, v in d.combination.items())
        print(f"    {d.name:8s} = {combo}")
    print(f"  residual gap kept/dropped: {report.residual_gap:.1e}")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    """Run a benchmark and print medians and ratios."""
    from study.bench import BENCHMARKS

    result = BENCHMARKS[args.target](repeats=args.repeats)
    if args.json:
        print(json.dumps({"name": result.name, "rows": result.rows, "notes": result.notes},
                         indent=2, default=float))
        return 0
    print(f"benchmark: {result.name}")
    for row in result.rows:
        print(f"  {row['case']}")
        verdict = f"target {row['target']}: {'met' if row['meets_target'] else 'NOT met'}"
        if "mean_z2" in row:
            print(f"    {verdict}")
            continue
        if "peak_mb" in row:
            peaks = ", ".join(f"{v:.1f}" for v in row["peak_mb"])
            print(f"    peak {peaks} MB | {verdict}")
            continue
        ref = row["reference_median_s"]
        ref_text = (f" | reference {ref * 1e3:.1f} ms | ratio {row['speedup']:.0f}x"
                    if np.isfinite(ref) else "")
        value = (f"{row['median_s']:.1f} s" if row["median_s"] >= 10
                 else f"{row['median_s'] * 1e3:.3f} ms")
        print(f"    median {value}{ref_text} | {verdict}")
    for note in result.notes:
        print(f"  note: {note}")
    return 0


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr (exit status 2)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"error: {message} (see {self.prog} --help)\n")


def _load_blocks(path: str) -> np.ndarray:
    try:
        arr = np.load(path, allow_pickle=False)
    except FileNotFoundError:
        raise UsageError(f"blocks file {path!r} not found") from None
    except (ValueError, OSError, EOFError) as exc:
        raise UsageError(f"blocks file {path!r} is not a readable .npy array "
                         f"({_one_line(exc)})") from None
    if not isinstance(arr, np.ndarray) or arr.ndim != 3:
        shape = getattr(arr, "shape", None)
        raise UsageError(f"blocks file {path!r} must hold an array of shape (n_poses, "
                         f"rows_per_pose, n_params), got shape {shape}")
    if not np.issubdtype(arr.dtype, np.floating) and not np.issubdtype(arr.dtype, np.integer):
        raise UsageError(f"blocks file {path!r} must hold numbers, got dtype {arr.dtype}")
    return arr.astype(float)


def _one_convention(conventions: list[Conventions]) -> Conventions:
    if len(conventions) != 1:
        raise UsageError("this command takes one --conventions preset; montecarlo takes a "
                         "comma-separated list")
    return conventions[0]


def _convention_options(conv: Conventions) -> str:
    """The options that reproduce ``conv`` on the command line."""
    from study.identification.conventions import FIELDS, PRESETS

    if conv.name != "custom":
        return f"--conventions {conv.name}"
    values = " ".join(f"--{f.replace('_', '-')} {getattr(conv, f)}" for f in FIELDS)
    return f"--conventions {next(iter(PRESETS))} {values}"


def cmd_select(args: argparse.Namespace) -> int:
    """Select poses from blocks (a .npy file or a data set folder)."""
    from sim.outputs import check_output_file, output_file
    from study.identification.conventions import from_arguments
    from study.selection import select

    criterion = args.criterion                   # checked by the parser (choices)
    conv = _one_convention(from_arguments(args))
    if args.blocks and args.dataset:
        raise UsageError("give either --blocks FILE.npy or a data set folder, not both")
    if args.blocks:
        blocks, source = _load_blocks(args.blocks), args.blocks
        if (args.length_unit or args.row_weighting or args.column_scaling) is not None:
            raise UsageError("--length-unit, --row-weighting and --column-scaling apply to "
                             "blocks the harness computes from a data set; blocks from "
                             "--blocks are used as given (only --spectrum applies)")
        conventions = {"name": "as given", "length_unit": "as given",
                       "spectrum": conv.spectrum, "row_weighting": "as given",
                       "column_scaling": "as given"}
    elif args.dataset:
        from study.identification.dataset_blocks import dataset_blocks

        ij = dataset_blocks(args.dataset, model=args.model, conventions=conv)
        blocks, source, conventions = ij.blocks, args.dataset, conv.to_dict()
    else:
        raise UsageError("no input: give --blocks FILE.npy or a data set folder")
    if args.iterations < 1:
        raise UsageError(f"--iterations must be >= 1, got {args.iterations}")
    if args.export_blocks is not None:
        check_output_file(args.export_blocks, args.force)
    rng = np.random.default_rng(args.seed)
    options = {"max_subsets": args.max_subsets} if args.search == "exhaustive" else {}
    result = select(blocks, args.k, criterion, args.search, rng=rng,
                    iterations=args.iterations, spectrum=conv.spectrum,
                    with_bound=not args.no_bound, progress=not args.json, **options)
    if args.export_blocks is not None:
        with output_file(args.export_blocks, args.force) as staging:
            np.save(staging, blocks)
    out = result.to_dict()
    out.update({"source": source, "conventions": conventions, "seed": args.seed})
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"{result.search} search, {criterion}, {args.k} of {result.n_poses} poses from "
          f"{source}; " + ", ".join(f"{k} {v}" for k, v in conventions.items()))
    print(f"  value {result.value:.6g} (rank {result.rank})"
          + (f", certified bound {result.bound:.6g}, gap {100 * result.gap:.3f}%"
             if result.gap is not None else ""))
    print(f"  selected (0-based): {out['selected']}")
    label = "removed in order" if result.search == "elimination" else "not selected"
    print(f"  {label} (0-based): {out['removed']}")
    print(f"  {result.seconds * 1e3:.1f} ms, {result.evaluations} spectra evaluated")
    if args.export_blocks:
        print(f"  blocks written to {args.export_blocks} (shape {blocks.shape})")
    return 0


def cmd_simulate(args: argparse.Namespace) -> int:
    """Simulate a data set and write it to a folder."""
    from sim.dataset import write_dataset
    from sim.outputs import output_folder
    from sim.scenarios import get_scenario
    from sim.simulate import simulate

    scenario = get_scenario(args.scenario)
    if args.verification < 0:                    # --poses: checked by _check_common
        raise UsageError(f"--verification must be >= 0, got {args.verification}")
    if not np.isfinite(args.noise_scale) or args.noise_scale < 0:
        raise UsageError(f"--noise-scale must be >= 0, got {args.noise_scale}")
    inputs = {"scenario": scenario.name, "poses": args.poses, "verification": args.verification,
              "seed": args.seed, "noise_scale": args.noise_scale}
    with output_folder(args.out, "simulate", inputs, args.force) as staging:
        data = simulate(scenario, args.poses, args.verification, args.seed, args.noise_scale)
        written = [p.name for p in write_dataset(data, staging)]
    errors = data.poses["error_mm"]
    print(f"scenario {scenario.name} (seed {args.seed}, noise scale {args.noise_scale:g}): "
          f"{len(data.poses)} calibration + {args.verification} verification poses")
    print(f"  tracker fit error of kept poses: mean {errors.mean():.3f} mm, range "
          f"{errors.min():.3f}-{errors.max():.3f} mm")
    print(f"  rejected: {data.truth.rejected}")
    for name in written:
        print(f"  wrote {args.out}/{name}")
    return 0


def cmd_calibrate(args: argparse.Namespace) -> int:
    """Calibrate on a data set; verify and compare with the truth when available."""
    from study.identification.dataset_blocks import parse_ids
    from study.reporting.calibration_report import calibration_report, format_report

    ids = parse_ids(args.poses) if args.poses else None
    report = calibration_report(args.dataset, ids, args.model, args.objective)
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(format_report(report))
    return 0


def cmd_import_ndi(args: argparse.Namespace) -> int:
    """Turn an NDI Track export and an encoder log into a data set folder."""
    from sim.dataset import write_dataset
    from sim.ndi import import_ndi
    from sim.outputs import output_folder

    inputs = {"tracker": str(Path(args.tracker).absolute()),
              "encoders": str(Path(args.encoders).absolute()), "tool": args.tool,
              "cutoff": args.cutoff}
    with output_folder(args.out, "import-ndi", inputs, args.force) as staging:
        data, report = import_ndi(args.tracker, args.encoders, args.tool, args.cutoff)
        written = [p.name for p in write_dataset(data, staging)]
    print(f"imported {report.kept} poses from {args.tracker} + {args.encoders}; skipped "
          f"{report.skipped or 'none'}")
    for name in written:
        print(f"  wrote {args.out}/{name}")
    return 0


def _earlier_report(folder: Path) -> bool:
    """A results folder written by ``reproduce`` before output markers existed."""
    try:
        summary = json.loads((folder / "summary.json").read_text())
        head = (folder / "report.md").read_text()[:40]
    except (OSError, ValueError):
        return False
    return (isinstance(summary, dict) and "calibration_full_pool_case_a" in summary
            and head.startswith("# Pose selection study"))


def cmd_reproduce(args: argparse.Namespace) -> int:
    """Run the paper's study on the simulated robot and write the report."""
    import time

    from sim.outputs import output_folder
    from sim.scenarios import get_scenario
    from study.experiments.protocol import ProtocolConfig, run_protocol
    from study.identification.conventions import from_arguments
    from study.reporting.report import write_report

    get_scenario(args.scenario)
    conv = _one_convention(from_arguments(args))
    t0 = time.perf_counter()
    config = ProtocolConfig(scenario=args.scenario, seed=args.seed, conventions=conv,
                            model=args.model, objective=args.objective)
    command = (f"python -m study reproduce --scenario {args.scenario} --seed {args.seed} "
               f"--model {args.model} --objective {args.objective} "
               + _convention_options(conv))
    inputs = {"command": command, "spread": not args.no_spread, "figures": not args.no_figures}
    with output_folder(args.out, "reproduce", inputs, args.force,
                       recognise=_earlier_report) as staging:
        study = run_protocol(config, progress=True)
        info = write_report(study, staging, command, spread_seeds=0 if args.no_spread else 10,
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
        print("  paper:                   translation 25.36 / 6.24 / 7.08 mm, rotation "
              "2.77 / 1.18 / 1.45 deg")
    full, paper = info["indices_full_pool"], info["paper_indices_full_pool"]
    for key in paper:
        print(f"  {key.replace('_', ' ')} full-pool index / paper: " + ", ".join(
            f"{c} {full[key][c] / paper[key][c]:.2f}" for c in full[key]))
    v = info["calibration_vs_paper"]
    print(f"  all {v['n']} calibration numbers vs paper: median ratio {v['median_ratio']:.2f}, "
          f"{100 * v['within_30_percent']:.0f} % within 30 %")
    if "elimination_equals_exhaustive" in info:
        print(f"  elimination = exhaustive: {info['elimination_equals_exhaustive']}")
    print("  time per part: " + ", ".join(f"{k} {v:.2f} s" for k, v in study.seconds.items()))
    print(f"  total {total:.1f} s")
    return 0


def cmd_montecarlo(args: argparse.Namespace) -> int:
    """Run (or resume) a Monte-Carlo study and summarise it."""
    from sim.outputs import replaced_atomically
    from study.experiments.montecarlo import run_study
    from study.experiments.statistics import sweep_summary
    from study.experiments.trials import CASES, SweepSpec, TrialSpec
    from study.identification.conventions import from_arguments
    from study.reporting.montecarlo_report import sweep_plot, write_summary

    out = Path(args.out)
    conventions = tuple(from_arguments(args))
    if args.k_sweep:
        spec = SweepSpec(scenario=args.scenario, pool=args.sweep_pool,
                         ks=tuple(args.sweep_ks), conventions=conventions,
                         objective=args.objective)
    else:
        pool, k = CASES[args.case]
        text = args.searches if args.searches is not None else (
            "elimination,random,exhaustive" if pool <= 20 else "elimination,random")
        searches = tuple(s.strip() for s in text.split(","))
        if not all(searches):
            raise UsageError(f"--searches {text!r} has an empty name; give a comma-separated "
                             "list such as elimination,random")
        if pool > 20 and "exhaustive" in searches:
            raise UsageError(f"exhaustive search is not feasible for --case {args.case} "
                             "(about 1e29 subsets); drop it from --searches")
        spec = TrialSpec(scenario=args.scenario, pool=pool, k=k, searches=searches,
                         conventions=conventions, objective=args.objective)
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
        text = (f"# k-sweep: {args.scenario} scenario, {args.trials} trials\n\nCommand: "
                f"`{command}`\n\n" + "".join(f"- conventions `{c.label}`: {c.describe()}\n"
                                             for c in conventions)
                + f"- calibration objective: {args.objective}\n\nTrue accuracy (translation, "
                "mm) against the number of poses; mean with a 95 % bootstrap interval; each "
                "criterion's elimination order against the random order at the same k: "
                "median paired difference (negative = better), Wilcoxon signed-rank, "
                "Holm-corrected over all rows.\n\n"
                + summary.to_markdown(index=False, floatfmt=".4g") + "\n\n![sweep](sweep.png)\n")
        with replaced_atomically(out / "summary.md") as path:
            path.write_text(text)
        print(summary.pivot_table(index="k", columns=["conventions", "method", "criterion"],
                                  values="mean").to_markdown(floatfmt=".3f"))
    else:
        from study.experiments.statistics import robustness_table

        answer = write_summary(out, report.table, args.scenario, command, args.seed,
                               conventions, args.objective)
        print(answer.to_markdown(index=False, floatfmt=".4g"))
        print()
        print(robustness_table(answer).to_markdown(index=False))
    print(f"summary: {out}/summary.md")
    return 0


def cmd_env_eval(args: argparse.Namespace) -> int:
    """Compare the baseline policies of PoseSelection-v0 on the same episodes."""
    from study.env.policies import evaluate_policies
    from study.identification.conventions import from_arguments

    conv = _one_convention(from_arguments(args))
    table = evaluate_policies(args.episodes, args.seed, pool_size=args.pool, k=args.k,
                              scenario=args.scenario, criterion=args.criterion,
                              conventions=conv)
    print(f"PoseSelection-v0, {args.k} of {args.pool} candidates, {args.scenario} scenario, "
          f"criterion {args.criterion}, {args.episodes} episodes (same seeds per policy); "
          f"{conv.describe()}")
    print(table.to_markdown(index=False, floatfmt=".4g"))
    return 0


def cmd_render(args: argparse.Namespace) -> int:
    """Draw the mechanism into a PNG (headless)."""
    from sim.kinematics import JOINT_RANGES
    from sim.outputs import output_file
    from sim.render import render_png

    pose = np.radians(np.array(args.pose, dtype=float))
    outside = ~np.isfinite(pose) | (pose < JOINT_RANGES[:, 0]) | (pose > JOINT_RANGES[:, 1])
    if outside.any():
        j = int(np.flatnonzero(outside)[0])
        raise UsageError(f"--pose {('J1', 'J2', 'J4', 'J5')[j]} = {args.pose[j]:g} deg is "
                         f"outside the joint range {np.degrees(JOINT_RANGES[j]).round(1).tolist()}"
                         " deg")
    if Path(args.out).suffix.lower() not in (".png", ".jpg", ".jpeg"):
        raise UsageError(f"--out {args.out!r} must end in .png or .jpg (the image format)")
    if not (16 <= args.width <= 8192 and 16 <= args.height <= 8192):
        raise UsageError(f"--width and --height must be 16..8192 pixels, got {args.width} x "
                         f"{args.height}")
    with output_file(args.out, args.force) as staging:
        render_png(staging, np.array(args.pose, dtype=float), width=args.width,
                   height=args.height)
    print(f"wrote {args.out}")
    return 0


def _add_force(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--force", action="store_true",
                        help="replace an existing output that is not this command's own "
                             "output for the same inputs")


def add_objective_argument(parser: argparse.ArgumentParser, default: str) -> None:
    """``--objective weighted|unweighted`` (see study.calibration.fit)."""
    from study.calibration import OBJECTIVES

    parser.add_argument("--objective", choices=OBJECTIVES, default=default,
                        help="calibration objective: weighted (noise-weighted least squares) | "
                             "unweighted (the paper's plain sum of squared pose errors, m and "
                             "rad); default: %(default)s")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand."""
    from study.bench import BENCHMARKS
    from study.calibration import DEFAULT_OBJECTIVE, PAPER_OBJECTIVE
    from study.experiments.trials import CASES
    from study.identification.conventions import add_arguments as add_convention_arguments
    from study.identification.indices import CRITERIA
    from study.selection import SEARCHES

    parser = _Parser(
        prog="python -m study",
        description="Kinematic calibration and pose-selection study harness "
                    "(Horne & Notash 4-DOF wire-actuated manipulator).")
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress details")
    parser.add_argument("--debug", action="store_true",
                        help="show the full traceback of an internal error")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND",
                                parser_class=_Parser)

    p = sub.add_parser("model", help="parameter table and identifiability of a model",
                       description="Print the calibration model's parameters (name, unit, "
                                   "nominal) and its identifiability over random poses.")
    p.add_argument("--model", choices=sorted(MODELS), default=DEFAULT_MODEL,
                   help="calibration model (default: %(default)s)")
    p.add_argument("--poses", type=int, default=200,
                   help="random poses stacked for the rank test (default: %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="seed of the random poses")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_model)

    p = sub.add_parser(
        "select", help="choose calibration poses by an observability index",
        description="Choose k poses from per-pose identification Jacobian blocks, from a "
                    ".npy file (used as given) or a data set folder (blocks at nominal).")
    p.add_argument("dataset", nargs="?", help="data set folder with poses.csv")
    p.add_argument("--blocks", metavar="FILE.npy",
                   help="float array (n_poses, rows_per_pose, n_params)")
    p.add_argument("-k", type=int, required=True, help="number of poses to select")
    p.add_argument("--criterion", default="O1", type=str.upper, choices=CRITERIA,
                   help="index to maximise (default: %(default)s)")
    p.add_argument("--search", default="elimination", choices=SEARCHES,
                   help="search (default: %(default)s)")
    p.add_argument("--iterations", type=int, default=100,
                   help="random subsets drawn by --search random (default: %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="seed of the numpy Generator")
    add_convention_arguments(p)
    p.add_argument("--model", choices=sorted(MODELS), default=DEFAULT_MODEL,
                   help="parameters of the blocks computed from a data set")
    p.add_argument("--no-bound", action="store_true",
                   help="skip the certified relaxation bound (O1, O3, O5)")
    p.add_argument("--export-blocks", metavar="FILE.npy", help="also write the blocks used")
    p.add_argument("--max-subsets", type=float, default=1e9,
                   help="refuse an exhaustive search over more subsets (default: %(default)g, "
                        "about 1.5 h)")
    _add_force(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_select)

    p = sub.add_parser("simulate", help="simulate a data set of the true robot",
                       description="Write poses.csv, verification.csv and truth.json of a "
                                   "simulated robot (see the README for the columns).")
    p.add_argument("--scenario", default="paper", help="clean|paper (default: %(default)s)")
    p.add_argument("--poses", type=int, default=20, help="calibration pool size")
    p.add_argument("--verification", type=int, default=110, help="verification poses")
    p.add_argument("--seed", type=int, default=0, help="root seed")
    p.add_argument("--noise-scale", type=float, default=1.0,
                   help="scales every random measurement error; 0 = noise-free")
    p.add_argument("--out", required=True, help="output folder")
    _add_force(p)
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("calibrate", help="calibrate, verify and (simulated data) compare "
                                         "with the truth",
                       description="Nonlinear least-squares calibration on DIR/poses.csv; "
                                   "verification on DIR/verification.csv if present; "
                                   "recovery and true accuracy if DIR/truth.json exists.")
    p.add_argument("dataset", help="data set folder")
    p.add_argument("--poses", help="pose ids to calibrate on, e.g. 0,2,5-9 (default: all)")
    p.add_argument("--model", choices=sorted(MODELS), default=DEFAULT_MODEL,
                   help="calibration model (default: %(default)s)")
    add_objective_argument(p, DEFAULT_OBJECTIVE)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_calibrate)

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
    p.add_argument("--no-spread", action="store_true",
                   help="skip the 10-robot seed-sensitivity table")
    _add_force(p)
    p.set_defaults(func=cmd_reproduce)

    p = sub.add_parser("montecarlo", help="repeat the protocol over many robots, with "
                                          "statistics (parallel, Dask, resumable)",
                       description="Monte-Carlo study: every trial its own true robot, pool, "
                                   "noise and random baseline from SeedSequence(S).spawn(N); "
                                   "resumable; writes OUT/trials.csv, trials.parquet and "
                                   "summary.md.")
    p.add_argument("--case", default="15of20", choices=sorted(CASES),
                   help="k of pool (default: %(default)s)")
    p.add_argument("--scenario", default="paper", help="clean|paper")
    p.add_argument("--trials", type=int, required=True, help="number of trials")
    p.add_argument("--seed", type=int, default=0, help="root seed")
    p.add_argument("--workers", type=int, default=None,
                   help="local worker processes (default: all cores)")
    p.add_argument("--dask", metavar="ADDRESS", help="run on a Dask scheduler, e.g. "
                                                     "tcp://127.0.0.1:8786")
    p.add_argument("--searches", default=None,
                   help="comma-separated searches (default elimination,random and, for "
                        "15of20, exhaustive)")
    add_convention_arguments(p, several=True)
    add_objective_argument(p, DEFAULT_OBJECTIVE)
    p.add_argument("--k-sweep", action="store_true",
                   help="true accuracy against k for random selection and each criterion")
    p.add_argument("--sweep-pool", type=int, default=200, help="pool of the k-sweep")
    p.add_argument("--sweep-ks", type=int, nargs="+",
                   default=[4, 5, 6, 8, 10, 15, 20, 30, 50, 75, 100], help="k values")
    p.add_argument("--out", required=True, help="study folder (resumed if it exists)")
    p.set_defaults(func=cmd_montecarlo)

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
    p.set_defaults(func=cmd_env_eval)

    p = sub.add_parser("import-ndi", help="import an NDI Track CSV export + encoder log",
                       description="Join tool transforms (Q0..Error blocks) of an NDI Track "
                                   "CSV export with an encoder log (frame, j1_deg, j2_deg, "
                                   "j4_deg, j5_deg) into DIR/poses.csv.")
    p.add_argument("tracker", help="NDI Track CSV export")
    p.add_argument("encoders", help="encoder log CSV")
    p.add_argument("--out", required=True, help="output data set folder")
    p.add_argument("--tool", type=int, default=1, help="tool block to use (1-based)")
    p.add_argument("--cutoff", type=float, default=None,
                   help="drop frames with fit error above this (mm), e.g. 0.30")
    _add_force(p)
    p.set_defaults(func=cmd_import_ndi)

    p = sub.add_parser("render", help="draw the mechanism into a PNG (headless)",
                       description="Render the nominal mechanism with MuJoCo (MUJOCO_GL=egl).")
    p.add_argument("--out", required=True, help="PNG file to write")
    p.add_argument("--pose", nargs=4, type=float, default=[20.0, 15.0, -25.0, 10.0],
                   metavar=("J1", "J2", "J4", "J5"), help="joint angles in degrees")
    p.add_argument("--width", type=int, default=960)
    p.add_argument("--height", type=int, default=720)
    _add_force(p)
    p.set_defaults(func=cmd_render)

    p = sub.add_parser("bench", help="speed benchmarks (medians, ratio to a reference)",
                       description="Time a part of the harness against a plain reference "
                                   "measured in the same run.")
    p.add_argument("target", choices=sorted(BENCHMARKS), help="what to benchmark")
    p.add_argument("--repeats", type=int, default=21, help="timed repeats (median is shown)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_bench)
    return parser


#: Largest pose count a command simulates or stacks (about 1 GB of blocks at 1e6 poses).
MAX_POSES = 1_000_000
#: Largest worker count (processes beyond this only add start-up time on one machine).
MAX_WORKERS = 256


def _check_common(args: argparse.Namespace) -> None:
    """Checks every command shares: counts, seeds, workers, sizes (before any work)."""
    for name in ("poses", "repeats", "trials", "episodes"):
        value = getattr(args, name, None)
        if isinstance(value, int) and value <= 0:
            raise UsageError(f"--{name} must be a positive integer, got {value}")
    for name in ("poses", "verification", "sweep_pool"):
        value = getattr(args, name, None)
        if isinstance(value, int) and value > MAX_POSES:
            raise UsageError(f"--{name.replace('_', '-')} {value:,} is more than the "
                             f"{MAX_POSES:,} poses this machine can hold; use fewer")
    seed = getattr(args, "seed", None)
    if isinstance(seed, int) and seed < 0:
        raise UsageError(f"--seed must be >= 0, got {seed}")
    workers = getattr(args, "workers", None)
    if workers is not None and not 1 <= workers <= MAX_WORKERS:
        raise UsageError(f"--workers must be between 1 and {MAX_WORKERS}, got {workers}")
    out = getattr(args, "out", None)
    if isinstance(out, str) and not out.strip():
        raise UsageError("--out is empty; give a folder or file name")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:          # usage errors print one line and exit 2; --help 0
        return int(exc.code or 0)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    np.set_printoptions(suppress=True)
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        _check_common(args)
        return func(args)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except (PosecalError, ValueError, FileNotFoundError, RuntimeError) as exc:
        # PosecalError is the library's own; ValueError and RuntimeError are what numpy,
        # scipy and argparse-level checks raise for input a user can fix
        print(f"error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except OSError as exc:                       # permissions, full disk, path is a file ...
        where = f" ({exc.filename})" if getattr(exc, "filename", None) else ""
        print(f"error: {exc.strerror or exc}{where}; check the path and its permissions",
              file=sys.stderr)
        return 2
    except MemoryError:
        print("error: not enough memory for this size; use fewer poses, subsets or trials",
              file=sys.stderr)
        return 2
    except Exception as exc:                     # a bug of ours, not the user's
        if args.debug:
            raise
        print(f"error: internal error ({type(exc).__name__}: {_one_line(exc)}); run with "
              "--debug for the traceback and please report it", file=sys.stderr)
        return 1


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


if __name__ == "__main__":
    sys.exit(main())
