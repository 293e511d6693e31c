"""``select --criterion IA|GA``: poses for the predicted mean or worst error over a region."""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from study.cli.common import UsageError, print_json, refuse_conventions


def run_accuracy(args: argparse.Namespace) -> int:
    """Select by IA or GA on a data set's pool; print it.

    IA: :mod:`study.selection.accuracy`; GA: :mod:`study.selection.worst_case`.
    """
    from study.selection import select
    from study.selection.accuracy import (
        POOL_CONVENTIONS,
        REGION_CONVENTIONS,
        ROTATION_WEIGHT,
        dataset_design,
    )

    name = args.criterion
    if args.blocks or not args.dataset:
        raise UsageError(f"--criterion {name} needs a data set folder (the region's blocks "
                         "come from its robot), not --blocks")
    refuse_conventions(args, f"{name} does not depend on the index conventions (it is "
                             "invariant to the parameters' scaling and weighs rows by the "
                             "noise model)")
    if args.export_blocks is not None:
        raise UsageError(f"--export-blocks writes an index's blocks; {name}'s are transformed "
                         "by its region: drop it")
    if args.search == "exact" and args.starts > 1:
        raise UsageError("--starts applies to greedy and exchange")
    if name == "GA":
        from study.selection.worst_case import WORST_CASE_SEARCHES

        if args.search not in WORST_CASE_SEARCHES:
            raise UsageError(f"--criterion GA (the predicted worst error over the region, not "
                             f"a spectral index) is searched by {', '.join(WORST_CASE_SEARCHES)}"
                             f"; not {args.search} (IA has every search)")
    from study.cli.search_options import search_options

    weight = ROTATION_WEIGHT if args.rotation_weight is None else args.rotation_weight
    design, where = dataset_design(args.dataset, args.model, args.region, weight)
    options = search_options(args)
    rng = np.random.default_rng(args.seed)
    if name == "GA":
        from study.selection.worst_case_search import select_worst_case

        result = select_worst_case(design, args.k, args.search, rng=rng,
                                   iterations=args.iterations, with_bound=not args.no_bound,
                                   **options)
    else:
        result = select(design.blocks, args.k, "O5", args.search, rng=rng,
                        iterations=args.iterations, spectrum="gram",
                        with_bound=not args.no_bound, progress=not args.json, **options)
    mean, worst = design.predicted(result.selected)
    # IA's value converts to the RMS on the same footing as its bound; GA's bound is IA's
    rms = design.rms_of(result.value) if name == "IA" else mean
    bound_rms = (design.rms_of(result.bound) if result.bound is not None
                 and np.isfinite(result.bound) else None)
    body = {**result.to_dict(), "criterion": name, "source": args.dataset,
            "predicted_rms_mm": rms, "predicted_max_mm": worst,
            "predicted_rms_bound_mm": bound_rms if name == "IA" else None,
            "predicted_max_bound_mm": bound_rms if name == "GA" else None,
            "region": where,
            "rotation_weight_mm_per_deg": weight, "seed": args.seed,
            "conventions": {"pool": dataclasses.asdict(POOL_CONVENTIONS),
                            "region": dataclasses.asdict(REGION_CONVENTIONS)},
            "value_meaning": _MEANING[name]}
    if args.json:
        print_json(body)
        return 0
    print(f"{args.search} search, {args.k} of {len(design.blocks)} poses from {args.dataset} "
          f"by {name} over {where}; 1 deg weighs {weight:g} mm")
    print(f"  {name}: predicted RMS pose error {rms:.4g} mm (max {worst:.4g} mm) for the "
          f"noise model 0.2 mm / 0.3 deg per row"
          + (f"; no subset's {'RMS' if name == 'IA' else 'max'} below {bound_rms:.4g} mm "
             "(certified)" if bound_rms else ""))
    if result.search == "exact":
        info = result.info
        print(f"    {'proved optimal' if info['exact'] else 'stopped by ' + info['stopped_by']}"
              f" after {info['nodes']} nodes; certified gap {100 * info['gap']:.3g} % (of "
              "1 / mean squared error)")
    print(f"    selected (0-based): {body['selected']}")
    print(f"    {result.seconds * 1e3:.1f} ms, {result.evaluations} "
          f"{'spectra' if name == 'IA' else 'covariances'} evaluated")
    return 0


_MEANING = {
    "IA": "O5 (gram) of the region-transformed blocks = 1 / predicted mean squared pose error "
          "(mm^2, 1 deg = rotation_weight mm)",
    "GA": "1 / predicted worst squared pose error over the region (mm^2, 1 deg = "
          "rotation_weight mm); its bound is IA's (1 / mean >= 1 / max)"}
