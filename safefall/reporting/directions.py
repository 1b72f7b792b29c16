"""The fall-direction report: how a controller does all the way round, against the locked joints.

A pilot does not choose which way they fall. This reads a generalisation sweep (``task=generalise``,
section 4.2's Figures 5.15/5.16 grid: 72 directions x 8 strengths x 3 arm poses at 1 kHz) of the
controller and one of the locked baseline, and gives per fall-direction bin and per arm pose:

* the head-hit rate (the share of the bin's falls whose head touches the floor) and
* the median head impact velocity (m/s) *over the falls whose head hits*: how hard the head lands
  when it lands (None where no head hits), so a bin a controller saves has a rate of 0 and no velocity.

Bins are ``bin_deg`` wide and centred on multiples of it (15 deg: ..., 345, 0, 15, ...), so the bin
of 0 deg is symmetric about forward; with the default 5-deg sweep each (bin, pose) cell holds
3 directions x 8 strengths = 24 falls. "worse" marks a cell where the controller's head-hit rate
is above locked's: issue 18's bar asks for none, and half of locked's rate or less over all falls.

``python -m safefall.reporting.directions controllers/forward/generalise_policy.json
--baseline controllers/forward/generalise_locked.json --figure directions.png`` prints the table;
``--also`` adds more controllers' sweeps to the figure (e.g. the directional ones beside ``any``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from safefall.reporting.tables import run_label

#: The pooled row over every arm pose.
ALL_POSES = "all"


def direction_bin(direction_deg: float, bin_deg: float = 15.0) -> float:
    """The centre (deg, in [0, 360)) of the bin of a fall direction; bins are centred on multiples of ``bin_deg``."""
    return float((np.floor((direction_deg % 360.0) / bin_deg + 0.5) * bin_deg) % 360.0)


def _cell(falls: list[dict]) -> dict[str, Any]:
    hits = [f for f in falls if f["head_hit"]]
    velocities = [float(f["head_impact_velocity_mps"]) for f in hits]
    return {"falls": len(falls), "head_hits": len(hits), "head_hit_rate": len(hits) / len(falls),
            "median_head_impact_velocity_mps": float(np.median(velocities)) if velocities else None}


def direction_table(sweep: dict[str, Any], bin_deg: float = 15.0) -> dict[str, dict[float, dict[str, Any]]]:
    """``{pose: {bin centre: cell}}`` for every arm pose of the sweep and ``"all"`` (every pose pooled);
    a cell holds ``falls``, ``head_hits``, ``head_hit_rate`` and ``median_head_impact_velocity_mps``."""
    if bin_deg <= 0 or 360.0 % bin_deg > 1e-9:
        raise ValueError(f"bin_deg={bin_deg} must be positive and divide 360")
    groups: dict[str, dict[float, list[dict]]] = {}
    for f in sweep["falls"]:
        b = direction_bin(f["direction_deg"], bin_deg)
        for pose in (f["arms"], ALL_POSES):
            groups.setdefault(pose, {}).setdefault(b, []).append(f)
    poses = [p for p in sweep.get("arm_poses", sorted(set(groups) - {ALL_POSES})) if p in groups] + [ALL_POSES]
    return {p: {b: _cell(groups[p][b]) for b in sorted(groups[p])} for p in poses}


def sector_rates(sweep: dict[str, Any], half_width_deg: float = 45.0) -> dict[str, float]:
    """Head-hit rate within ``half_width_deg`` of each direction's axis (forward, left, backward,
    right; a fall on a sector's edge counts in both): what issue 18 compares an ``any`` controller
    with the directional ones on (within +-45 deg of forward and of backward)."""
    from safefall.simulation.falls import DIRECTIONS, degrees_off

    out = {}
    for name, axis in DIRECTIONS.items():
        inside = [f["head_hit"] for f in sweep["falls"]
                  if degrees_off(f["direction_deg"], axis) <= half_width_deg + 1e-9]
        out[name] = sum(inside) / len(inside) if inside else float("nan")
    return out


def compare(sweep: dict[str, Any], baseline: dict[str, Any], bin_deg: float = 15.0) -> dict[str, Any]:
    """The report of one controller against a baseline (locked) over the same sweep grid.

    ``rows``: one per (pose, bin) with both cells and ``worse`` (controller rate above the baseline's);
    ``summary``: overall rates, their ratio and the number of worse cells (arm poses only, not "all")."""
    mine = {(f["arms"], round(f["direction_deg"], 6), f.get("strength")) for f in sweep["falls"]}
    theirs = {(f["arms"], round(f["direction_deg"], 6), f.get("strength")) for f in baseline["falls"]}
    if mine != theirs:
        raise ValueError(f"the sweeps of {sweep['controller']!r} and {baseline['controller']!r} hold different "
                         f"falls ({len(mine ^ theirs)} differ); run both with the same generalise.* settings")
    a, b = direction_table(sweep, bin_deg), direction_table(baseline, bin_deg)
    rows = []
    for pose in a:
        for centre, cell in a[pose].items():
            base = b[pose][centre]
            rows.append({"arms": pose, "direction_deg": centre, "controller": cell, "baseline": base,
                         "worse": cell["head_hit_rate"] > base["head_hit_rate"]})
    rate = lambda s: sum(f["head_hit"] for f in s["falls"]) / len(s["falls"])  # noqa: E731
    overall, base_overall = rate(sweep), rate(baseline)
    worse = [r for r in rows if r["worse"] and r["arms"] != ALL_POSES]
    return {"controller": sweep["controller"], "baseline": baseline["controller"], "bin_deg": bin_deg,
            "control_hz": sweep.get("control_hz"), "rows": rows,
            "sectors": {"controller": sector_rates(sweep), "baseline": sector_rates(baseline)},
            "summary": {"falls": len(sweep["falls"]), "head_hit_rate": overall, "baseline_head_hit_rate": base_overall,
                        "ratio_to_baseline": overall / base_overall if base_overall else None,
                        "cells": sum(r["arms"] != ALL_POSES for r in rows), "cells_worse": len(worse),
                        "worse": [f"{r['arms']} {r['direction_deg']:g}" for r in worse]}}


def format_report(report: dict[str, Any], markdown: bool = False) -> str:
    """One row per direction bin; per arm pose the controller's and the baseline's head-hit rate
    (``c/l``) and median head impact velocity over the hits; ``*`` marks a worse cell."""
    poses = list(dict.fromkeys(r["arms"] for r in report["rows"]))
    by = {(r["arms"], r["direction_deg"]): r for r in report["rows"]}
    bins = sorted({r["direction_deg"] for r in report["rows"]})
    v = lambda x: "-" if x is None else f"{x:.1f}"  # noqa: E731
    header = ["dir"] + [f"{p} rate c/l" for p in poses] + [f"{p} v c/l" for p in poses]
    lines = []
    for centre in bins:
        cells = [by[(p, centre)] for p in poses]
        rates = [f"{r['controller']['head_hit_rate']:.2f}/{r['baseline']['head_hit_rate']:.2f}{'*' if r['worse'] else ''}"
                 for r in cells]
        vels = [f"{v(r['controller']['median_head_impact_velocity_mps'])}/"
                f"{v(r['baseline']['median_head_impact_velocity_mps'])}" for r in cells]
        lines.append([f"{centre:g}", *rates, *vels])
    s = report["summary"]
    ratio = "-" if s["ratio_to_baseline"] is None else f"{s['ratio_to_baseline']:.2f}"
    foot = (f"{report['controller']} against {report['baseline']}, {s['falls']} falls, bins of {report['bin_deg']:g} deg "
            f"(0 = forward, 90 = the pilot's left): head-hit rate {s['head_hit_rate']:.2f} against "
            f"{s['baseline_head_hit_rate']:.2f} (ratio {ratio}); "
            f"worse than {report['baseline']} (*) in {s['cells_worse']} of {s['cells']} (bin, arm pose) cells; "
            "velocities are medians over the falls whose head hits (m/s)")
    from safefall.reporting.tables import format_rows

    return format_rows(header, lines, foot, markdown)


def polar_figure(report: dict[str, Any], others: Sequence[dict[str, Any]] = ()):
    """Head-hit rate (radius, 0-1) by fall direction (angle; 0 deg = forward, up; the pilot's left
    on the left), one panel per arm pose and one for all poses: the controller (orange), locked
    (blue) and any ``others`` (reports against the same baseline, e.g. directional controllers);
    red wedges mark the bins where the controller is worse than locked."""
    import matplotlib.pyplot as plt

    from safefall.reporting.plots import BASELINE, CONTROLLER

    poses = list(dict.fromkeys(r["arms"] for r in report["rows"]))
    fig, axes = plt.subplots(1, len(poses), subplot_kw={"projection": "polar"}, figsize=(4.8 * len(poses), 5.0),
                             gridspec_kw={"wspace": 0.45})
    axes = np.atleast_1d(axes)
    width = np.radians(report["bin_deg"])
    extra_colours = ["#2ca02c", "#9467bd", "#8c564b", "#e377c2"]

    def line(ax, rep, pose, key, colour, label, style="-"):
        rows = sorted((r for r in rep["rows"] if r["arms"] == pose), key=lambda r: r["direction_deg"])
        theta = np.radians([r["direction_deg"] for r in rows] + [rows[0]["direction_deg"]])
        rate = [r[key]["head_hit_rate"] for r in rows] + [rows[0][key]["head_hit_rate"]]
        ax.plot(theta, rate, style, color=colour, lw=1.8, label=label)

    for ax, pose in zip(axes, poses):
        for r in report["rows"]:
            if r["arms"] == pose and r["worse"]:
                ax.bar(np.radians(r["direction_deg"]), 1.0, width=width, color="red", alpha=0.15, lw=0)
        line(ax, report, pose, "baseline", BASELINE, report["baseline"])
        for k, other in enumerate(others):
            line(ax, other, pose, "controller", extra_colours[k % len(extra_colours)], other["controller"], "--")
        line(ax, report, pose, "controller", CONTROLLER, report["controller"])
        ax.set_theta_zero_location("N")
        ax.set_ylim(0, 1)
        ax.set_rticks([0.25, 0.5, 0.75, 1.0])
        ax.set_rlabel_position(112)
        ax.tick_params(labelsize=8)
        ax.set_title(f"arms {pose}" if pose != ALL_POSES else "all arm poses", pad=14)
    axes[0].legend(loc="lower left", bbox_to_anchor=(-0.25, -0.18), fontsize=8)
    s = report["summary"]
    fig.suptitle(f"head-hit rate by fall direction (0 deg = forward, up): {report['controller']} "
                 f"{s['head_hit_rate']:.2f}, {report['baseline']} {s['baseline_head_hit_rate']:.2f}; "
                 f"red: worse than {report['baseline']} ({s['cells_worse']} of {s['cells']} cells)")
    return fig


def _load(path: Path, parser: argparse.ArgumentParser) -> dict[str, Any]:
    if not path.is_file():
        parser.error(f"no sweep at {path} (python run.py task=generalise ... writes generalise_<controller>.json)")
    try:
        sweep = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        parser.error(f"{path} is not a sweep JSON: {err}")
    if not isinstance(sweep, dict) or "falls" not in sweep or "controller" not in sweep:
        parser.error(f"{path} is not a generalisation sweep (no 'falls' / 'controller')")
    if sweep["controller"] == "policy":  # name a trained policy by its folder (controllers/forward -> "forward"):
        # the checkpoint's, which the sweep records, else the sweep's own (sweeps written before it did)
        folder = Path(sweep["checkpoint"]) if sweep.get("checkpoint") else path.resolve().parent
        folder = folder.parent if folder.suffix == ".pt" else folder
        label = run_label(folder) + (" mirror-averaged" if sweep.get("mirror_average") else "")
        sweep = {**sweep, "controller": label}
    if sweep.get("route"):  # a fall state machine: say which axes it hands to other controllers (and which to a mirror image)
        axes = [f"{axis} (mirrored)" if (target or {}).get("mirrored") else axis for axis, target in sweep["route"].items()]
        sweep = {**sweep, "controller": f"{sweep['controller']}, routing {'/'.join(axes)}"}
    return sweep


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m safefall.reporting.directions", description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("sweep", type=Path, help="the controller's generalise_<controller>.json")
    parser.add_argument("--baseline", type=Path, required=True, help="the locked sweep (generalise_locked.json)")
    parser.add_argument("--also", type=Path, nargs="*", default=[], help="more controllers' sweeps for the figure")
    parser.add_argument("--bin-deg", type=float, default=15.0)
    parser.add_argument("--figure", type=Path, default=None, help="write the polar figure here (PNG)")
    parser.add_argument("--json", type=Path, default=None, help="write the report here")
    parser.add_argument("--markdown", action="store_true", help="print the table as Markdown")
    args = parser.parse_args(argv)
    baseline = _load(args.baseline, parser)
    try:
        report = compare(_load(args.sweep, parser), baseline, args.bin_deg)
        others = [compare(_load(p, parser), baseline, args.bin_deg) for p in args.also]
    except ValueError as err:
        parser.error(str(err))
    print(format_report(report, markdown=args.markdown))
    print("head-hit rate within 45 deg of each axis:")
    for rep, key in [(report, "controller"), (report, "baseline")] + [(o, "controller") for o in others]:
        name = rep["controller"] if key == "controller" else rep["baseline"]
        print(f"  {name:>12s}  " + "  ".join(f"{d} {v:.2f}" for d, v in rep["sectors"][key].items()))
    if args.json:
        from safefall.checkpoint import write_json_atomic

        write_json_atomic(args.json, report)
    if args.figure:
        from safefall.reporting.plots import save

        print(save(polar_figure(report, others), args.figure))


if __name__ == "__main__":
    main()
