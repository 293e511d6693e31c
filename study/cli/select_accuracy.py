"""``select --criterion IA``: poses chosen for the predicted pose error over a region."""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from study.cli.common import UsageError, print_json, refuse_conventions


def run_accuracy(args: argparse.Namespace) -> int:
    """Select by IA (:mod:`study.selection.accuracy`) on a data set's pool; print it."""
    from study.selection import select
    from study.selection.accuracy import (
        POOL_CONVENTIONS,
        REGION_CONVENTIONS,
        ROTATION_WEIGHT,
        dataset_design,
    )

    if args.blocks or not args.dataset:
        raise UsageError("--criterion IA needs a data set folder (the region's blocks come "
                         "from its robot), not --blocks")
    refuse_conventions(args, "IA does not depend on the index conventions (it is invariant "
                             "to the parameters' scaling and weighs rows by the noise model)")
    if args.export_blocks is not None:
        raise UsageError("--export-blocks writes an index's blocks; IA's are transformed by "
                         "its region: drop it")
    if args.search == "exact" and args.starts > 1:
        raise UsageError("--starts applies to greedy and exchange")
    from study.cli.search_options import search_options

    weight = ROTATION_WEIGHT if args.rotation_weight is None else args.rotation_weight
    design, where = dataset_design(args.dataset, args.model, args.region, weight)
    options = search_options(args)
    result = select(design.blocks, args.k, "O5", args.search,
                    rng=np.random.default_rng(args.seed), iterations=args.iterations,
                    spectrum="gram", with_bound=not args.no_bound, progress=not args.json,
                    **options)
    _, worst = design.predicted(result.selected)
    rms = design.rms_of(result.value)          # on the same footing as the bound
    bound_rms = (design.rms_of(result.bound) if result.bound is not None
                 and np.isfinite(result.bound) else None)
    body = {**result.to_dict(), "criterion": "IA", "source": args.dataset,
            "predicted_rms_mm": rms, "predicted_max_mm": worst,
            "predicted_rms_bound_mm": bound_rms, "region": where,
            "rotation_weight_mm_per_deg": weight, "seed": args.seed,
            "conventions": {"pool": dataclasses.asdict(POOL_CONVENTIONS),
                            "region": dataclasses.asdict(REGION_CONVENTIONS)},
            "value_meaning": "O5 (gram) of the region-transformed blocks = 1 / predicted "
                             "mean squared pose error (mm^2, 1 deg = rotation_weight mm)"}
    if args.json:
        print_json(body)
        return 0
    print(f"{args.search} search, {args.k} of {len(design.blocks)} poses from {args.dataset} "
          f"by IA over {where}; 1 deg weighs {weight:g} mm")
    print(f"  IA: predicted RMS pose error {rms:.4g} mm (max {worst:.4g} mm) for the noise "
          f"model 0.2 mm / 0.3 deg per row"
          + (f"; no subset below {bound_rms:.4g} mm (certified)" if bound_rms else ""))
    if result.search == "exact":
        info = result.info
        print(f"    {'proved optimal' if info['exact'] else 'stopped by ' + info['stopped_by']}"
              f" after {info['nodes']} nodes; certified gap {100 * info['gap']:.3g} % (of "
              "1 / mean squared error)")
    print(f"    selected (0-based): {body['selected']}")
    print(f"    {result.seconds * 1e3:.1f} ms, {result.evaluations} spectra evaluated")
    return 0
