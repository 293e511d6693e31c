"""``python -m study bench``: run a benchmark and print medians and ratios."""

from __future__ import annotations

import argparse

import numpy as np

from study.cli.common import Subparsers, print_json


def add_parser(sub: Subparsers) -> None:
    """Register the command's parser on the subparsers ``sub``."""
    from study.choices import BENCHMARK_NAMES

    p = sub.add_parser("bench", help="speed benchmarks (medians, ratio to a reference)",
                       description="Time a part of the harness against a plain reference "
                                   "measured in the same run.")
    p.add_argument("target", choices=sorted(BENCHMARK_NAMES), help="what to benchmark")
    p.add_argument("--repeats", type=int, default=21, help="timed repeats (median is shown)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run a benchmark and print medians and ratios."""
    from study.bench import BENCHMARKS

    result = BENCHMARKS[args.target](repeats=args.repeats)
    if args.json:
        print_json({"name": result.name, "rows": result.rows, "notes": result.notes})
        return 0
    print(f"benchmark: {result.name}")
    for row in result.rows:
        print(f"  {row['case']}")
        verdict = f"target {row['target']}: {'met' if row['meets_target'] else 'NOT met'}"
        if "median_s" not in row:                 # a statistical check, not a timing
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
