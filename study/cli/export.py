"""``python -m study export``: a calibration, out of the harness, in the robot's own format.

``--format urdf`` (a URDF robot's data set): the robot's URDF with the calibrated joint
origins written back, plus a ``tracker`` frame fixed to the base link and a
``<tool>_measured`` frame fixed to the tool link (:mod:`sim.serial.export`). ``--format
yaml`` (any data set): the identified parameters with their standard deviations and 95 %
intervals, the row noise and the RMS, in the units the ``calibrate`` report uses.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

from study.cli.common import Subparsers, UsageError, add_force, add_objective_argument

FORMATS = ("urdf", "mjcf", "yaml")


def add_parser(sub: Subparsers) -> None:
    """Register the command's parser on the subparsers ``sub``."""
    from study.choices import DEFAULT_OBJECTIVE

    p = sub.add_parser("export", help="write a calibration as URDF (serial robots) or YAML",
                       description="Calibrate DIR as `calibrate` does and write the result in "
                                   "a form other software reads: the robot's URDF with the "
                                   "calibrated joint origins, or a YAML of the identified "
                                   "parameters with their standard deviations.")
    p.add_argument("dataset", help="data set folder")
    p.add_argument("--format", required=True, choices=FORMATS,
                   help="urdf (a URDF robot), mjcf (the platform) or yaml (any)")
    p.add_argument("--out", required=True, help="file to write (.urdf, .xml or .yaml)")
    p.add_argument("--poses", help="pose ids to calibrate on, e.g. 0,2,5-9 (default: all)")
    add_objective_argument(p, DEFAULT_OBJECTIVE)
    p.add_argument("--compliance", action="store_true",
                   help="serial robots: identify the joints' compliance too (as calibrate "
                        "--compliance); YAML lists them, a URDF has no element for them and "
                        "gets the frames fitted beside them")
    add_force(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Calibrate the data set and write the chosen format."""
    from sim.dataset import dataset_robot
    from sim.outputs import check_output_file, output_file
    from study.identification.dataset_blocks import parse_ids

    suffix = {"urdf": ".urdf", "mjcf": ".xml", "yaml": ".yaml"}[args.format]
    if not args.out.endswith(suffix):
        raise UsageError(f"--out {args.out!r} must end in {suffix} for --format {args.format}")
    if not Path(args.dataset).is_dir():
        raise UsageError(f"data set folder {args.dataset} not found")
    settings = dataset_robot(args.dataset).settings
    serial = settings is not None
    if args.format == "urdf" and not serial:
        raise UsageError(f"{args.dataset} is the platform's data set: --format urdf writes a "
                         "URDF robot's calibration (the platform's MJCF export is not built); "
                         "use --format yaml")
    if args.format == "mjcf" and serial:
        raise UsageError(f"{args.dataset} is a serial robot's data set: --format mjcf writes "
                         "the platform's calibrated MJCF; use --format urdf (or yaml)")
    check_output_file(args.out, args.force)       # refused before the calibration runs
    ids = parse_ids(args.poses) if args.poses is not None else None
    if args.compliance and not serial:
        raise UsageError(f"--compliance is for serial robots' data sets; {args.dataset} is "
                         "the platform's")
    if args.format == "mjcf":
        return _export_platform_mjcf(args, ids)
    if args.format == "urdf":
        from sim.serial.dataset import serial_robot_of
        from sim.serial.export import calibrated_urdf, write_urdf
        from sim.serial.robot import load_robot
        from study.calibration.dataset_fit import dataset_fit

        if Path(settings.robot).suffix.lower() != ".urdf":
            raise UsageError(f"{args.dataset}'s robot is {Path(settings.robot).name}, not a "
                             "URDF: --format urdf needs a URDF robot; use --format yaml")
        calibration = dataset_fit(args.dataset, ids, objective=args.objective,
                                  compliance=args.compliance)
        seen, table, fit = (serial_robot_of(calibration.data), calibration.table,
                            calibration.result)
        nominal = load_robot(settings.robot, settings.base, settings.tool)
        tree, tracker, tool = calibrated_urdf(nominal, seen, fit.parameters)
        with output_file(args.out, args.force) as staging:
            write_urdf(tree, staging)
        print(f"wrote {args.out}: {seen.chain.name} calibrated on {len(table)} poses "
              f"({fit.objective} objective, {len(fit.x)} base parameters); frames "
              f"{tracker!r} (the tracker, fixed to {nominal.chain.base!r}) and {tool!r} (the "
              f"measured point, fixed to {seen.chain.tool!r})")
        if args.compliance:
            print("  the joint compliances are not in the URDF (it has no element for them): "
                  "export --format yaml --compliance lists them")
        return 0
    from study.reporting.calibration_report import calibration_report

    report = calibration_report(args.dataset, ids, None, args.objective,
                                compliance=args.compliance)
    with output_file(args.out, args.force) as staging:
        Path(staging).write_text(to_yaml(_yaml_document(report, args.dataset)))
    print(f"wrote {args.out}: {len(report['parameters'])} identified parameters with std")
    return 0


def _export_platform_mjcf(args: argparse.Namespace, ids: list[int] | None) -> int:
    """The platform's MJCF with the calibrated chain parameters (sim/mjcf.py writes it)."""
    from sim.mjcf import platform_xml
    from sim.outputs import output_file
    from sim.truth import TrueRobot
    from study.calibration.dataset_fit import dataset_fit

    calibration = dataset_fit(args.dataset, ids, objective=args.objective)
    table, result = calibration.table, calibration.result
    params = result.parameters
    offsets = ", ".join(f"{j} {math.degrees(params[f'offset{j[1]}']):+.6g} deg"
                        for j in ("J1", "J2", "J4", "J5"))
    note = (f"  <!-- Calibrated by `python -m study export` from {args.dataset} "
            f"({len(table)} poses, model {result.model.name}, {result.objective} "
            f"objective). Joint angle = encoder reading + offset: {offsets}. -->\n")
    xml = platform_xml(TrueRobot(params=params))
    head, _, rest = xml.partition("\n")
    with output_file(args.out, args.force) as staging:
        Path(staging).write_text(head + "\n" + note + rest)
    print(f"wrote {args.out}: the platform with {result.model.n_parameters} calibrated "
          f"parameters ({len(table)} poses, {result.objective} objective); joint angle = "
          f"encoder reading + offset ({offsets})")
    return 0


def _yaml_document(report: dict[str, Any], dataset: str) -> dict[str, Any]:
    keep = ("name", "unit", "nominal", "identified", "std", "ci95_low", "ci95_high", "dof")
    return {"dataset": str(dataset), "robot": report.get("robot") or "platform",
            "model": report.get("model"), "objective": report["objective"],
            "n_poses": report["n_poses"], "converged": report["converged"],
            "row_sigma": report["row_sigma"], "noise_estimate": report["noise_estimate"],
            "rms": report["rms"],
            "parameters": [{k: p[k] for k in keep if k in p} for p in report["parameters"]]}


def to_yaml(value: Any, indent: int = 0) -> str:
    """A small YAML writer for nested dicts, lists, strings and numbers (no library needed).

    Strings are written JSON-quoted (valid YAML); non-finite numbers as ``.nan``/``.inf``.
    """
    pad = " " * indent
    if isinstance(value, dict):
        lines = []
        for key, item in value.items():
            if isinstance(item, dict | list) and item:
                lines.append(f"{pad}{key}:\n{to_yaml(item, indent + 2)}")
            else:
                lines.append(f"{pad}{key}: {_scalar(item)}")
        return "\n".join(lines) + ("\n" if indent == 0 else "")
    if isinstance(value, list):
        lines = []
        for item in value:
            if isinstance(item, dict) and item:
                body = to_yaml(item, indent + 2).splitlines()
                lines.append(f"{pad}- {body[0].lstrip()}")
                lines.extend(body[1:])
            else:
                lines.append(f"{pad}- {_scalar(item)}")
        return "\n".join(lines)
    return f"{pad}{_scalar(value)}"


def _scalar(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        if math.isnan(value):
            return ".nan"
        if math.isinf(value):
            return ".inf" if value > 0 else "-.inf"
        return repr(float(value)) if isinstance(value, float) else str(value)
    if isinstance(value, dict | list):        # empty
        return "{}" if isinstance(value, dict) else "[]"
    return json.dumps(str(value))
