"""The thesis's figures from ``results.json`` files (matplotlib, headless).

* :func:`case_impacts` - Figure 5.3: max impact force and velocity per Table 2 body, head first.
* :func:`category_impacts` - Figures 5.4-5.7: each impact category across the test cases.
* :func:`torque_traces` - Figures 5.2 / 5.9: actuator torques with first knee/hand/pelvis contact.
* :func:`rubric_figure` - Tables 5.1 / 5.2 as a colour table.
* :func:`polar_head_impact` - Figures 5.15 / 5.16: head impact over fall direction and strength.
* :func:`seed_summary` - head hits and head impact velocity across seeds and directions.
* :func:`learning_curve_figure` - head-hit rates against environment steps and wall-clock.

Every function takes the results dict(s), draws into a new figure and returns it; ``save``
writes PNGs. The controller is drawn in orange, the baseline in blue, as in the thesis.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import matplotlib.pyplot as plt  # headless machines fall back to the Agg backend by themselves
import numpy as np

from safefall.simulation.model import PART_NAMES

CONTROLLER, BASELINE = "#ff7f0e", "#1f77b4"
CATEGORY_LABELS = {"head": "head", "torso_waist": "torso and waist", "pelvis_thighs_upper_arms":
                   "pelvis, thighs and upper arms", "shins_knees_lower_arms": "shins, knees, lower arms and hands"}


def _label(results: dict) -> str:
    return f"{results['controller']}"


def _pairs(results: dict) -> list[tuple[dict, str]]:
    out = [(results, CONTROLLER)]
    if "baseline" in results:
        out.insert(0, (results["baseline"], BASELINE))
    return out


def _bars(ax, labels: Sequence[str], series: list[tuple[list[float], str, str]], ylabel: str) -> None:
    x = np.arange(len(labels))
    width = 0.8 / max(len(series), 1)
    for k, (values, colour, name) in enumerate(series):
        vals = [np.nan if v is None else v for v in values]
        ax.bar(x + (k - (len(series) - 1) / 2) * width, vals, width, color=colour, label=name)
    ax.set_xticks(x, labels, rotation=45, ha="right")
    ax.set_ylabel(ylabel)
    ax.grid(axis="y", alpha=0.3)


def case_impacts(results: dict, case: str = "T0"):
    """Max impact force (left) and impact velocity (right) per body in one case (Figure 5.3)."""
    fig, (af, av) = plt.subplots(1, 2, figsize=(11, 4))
    bodies = [b.replace("_", " ") for b in PART_NAMES]
    forces, vels = [], []
    for res, colour in _pairs(results):
        c = res["cases"][case]["bodies"]
        forces.append(([c[b]["max_force_N"] for b in PART_NAMES], colour, _label(res)))
        vels.append(([c[b]["impact_velocity_mps"] for b in PART_NAMES], colour, _label(res)))
    _bars(af, bodies, forces, "max impact force (N)")
    _bars(av, bodies, vels, "impact velocity (m/s)")
    af.legend()
    fig.suptitle(f"{case}, {results['direction']} fall: impacts per body (head first)")
    fig.tight_layout()
    return fig


def category_impacts(results: dict):
    """Each impact category's max force and impact velocity across the cases (Figures 5.4-5.7)."""
    cases = list(results["cases"])
    fig, axes = plt.subplots(4, 2, figsize=(11, 12), sharex=True)
    for row, (cat, label) in enumerate(CATEGORY_LABELS.items()):
        forces, vels = [], []
        for res, colour in _pairs(results):
            c = [res["cases"][k]["categories"][cat] for k in cases]
            forces.append(([e["max_force_N"] for e in c], colour, _label(res)))
            vels.append(([e["impact_velocity_mps"] for e in c], colour, _label(res)))
        _bars(axes[row, 0], cases, forces, "max force (N)")
        _bars(axes[row, 1], cases, vels, "impact velocity (m/s)")
        axes[row, 0].set_title(label)
        axes[row, 1].set_title(label)
    axes[0, 0].legend()
    fig.suptitle(f"{results['direction']} fall: impacts per category over the test cases (no bar: no contact)")
    fig.tight_layout()
    return fig


def torque_traces(results: dict, case: str = "T0"):
    """Actuator torques of one case, left and right, with the first contact of knee, hand and
    pelvis marked (Figures 5.2 / 5.9)."""
    c = results["cases"][case]
    ts = c["timeseries"]
    t = np.asarray(ts["t"])
    torque = np.asarray(ts["actuator_torque"])
    titles = ["hip ab/adduction", "hip flexion/extension", "knee", "ankle flexion/extension"]
    fig, axes = plt.subplots(2, 2, figsize=(11, 6), sharex=True)
    marks = {p: c["bodies"][p].get("first_contact_s") for p in ("knee", "hand", "pelvis")}
    for j, ax in enumerate(axes.flat):
        ax.plot(t, torque[:, j], label="right")
        ax.plot(t, torque[:, j + 4], label="left")
        ax.set_title(titles[j])
        ax.set_ylabel("torque (Nm)")
        for (part, when), style in zip(marks.items(), ("--", ":", "-.")):
            if when is not None:
                ax.axvline(when, color="k", ls=style, lw=1, label=f"{part} contact {when:.2f} s")
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("time (s)")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(f"{case}, {results['direction']} fall, controller {results['controller']}: actuator torques")
    fig.tight_layout()
    return fig


def rubric_figure(results: dict):
    """E1-E6 per case as a colour table (Tables 5.1 / 5.2)."""
    from safefall.reporting.rubric import CRITERIA

    cases = list(results["cases"])
    scores = np.array([[results["cases"][c]["rubric"][e] for c in cases] for e in CRITERIA], dtype=float)
    fig, ax = plt.subplots(figsize=(1.0 + 0.8 * len(cases), 3.6))
    ax.imshow(scores, cmap="RdYlGn", vmin=1, vmax=3)
    for (i, j), v in np.ndenumerate(scores):
        ax.text(j, i, f"{v:.0f}", ha="center", va="center")
    ax.set_xticks(range(len(cases)), cases)
    ax.set_yticks(range(len(CRITERIA)), [f"{e} (avg {scores[i].mean():.1f})" for i, e in enumerate(CRITERIA)])
    ax.set_title(f"computed rubric (Table 4.2), {results['controller']}, {results['direction']}: 1 worst, 3 best")
    fig.tight_layout()
    return fig


def polar_head_impact(sweep: dict, quantity: str = "head_max_force_N"):
    """Head impact over fall direction (angle) and strength (radius: initial speed), one panel
    per arm pose (Figures 5.15 / 5.16)."""
    poses = sweep["arm_poses"]
    fig, axes = plt.subplots(1, len(poses), subplot_kw={"projection": "polar"}, figsize=(5.6 * len(poses), 5.0),
                             gridspec_kw={"wspace": 0.35})
    axes = np.atleast_1d(axes)
    dirs = np.radians(np.asarray(sweep["directions_deg"]))
    speeds = np.asarray(sweep["velocities_mps"])
    step = dirs[1] - dirs[0] if len(dirs) > 1 else 2 * np.pi
    vmax = max(max(f[quantity] for f in sweep["falls"]), 1e-9)
    mesh = None
    for ax, pose in zip(axes, poses):
        grid = np.full((len(speeds), len(dirs)), np.nan)
        for f in sweep["falls"]:
            if f["arms"] == pose:
                grid[f["strength"], f["direction_index"]] = f[quantity]
        theta = np.concatenate([dirs - step / 2, [dirs[-1] + step / 2]])
        ds = speeds[1] - speeds[0] if len(speeds) > 1 else 0.05
        r = np.concatenate([speeds - ds / 2, [speeds[-1] + ds / 2]])
        mesh = ax.pcolormesh(theta, r, grid, cmap="viridis", vmin=0, vmax=vmax, shading="flat")
        ax.set_title(f"arms {pose}", pad=14)
        ax.set_theta_zero_location("N")  # forward up, the pilot's left (+90 deg) on the left
        ax.set_ylim(0, r[-1])
        ax.set_rticks([round(float(v), 2) for v in speeds[[0, len(speeds) // 2, -1]]])
        ax.set_rlabel_position(112)
        ax.tick_params(labelsize=8)
    label = "max head impact force (N)" if "force" in quantity else "head impact velocity (m/s)"
    fig.colorbar(mesh, ax=list(axes), shrink=0.8, label=label)
    fig.suptitle(f"{sweep['controller']}: {label} by fall direction (angle; 0 deg = forward, up) and initial "
                 "speed (radius, m/s; tilt and rotation grow with it)")
    return fig


def seed_summary(table: dict):
    """Head hits and max head impact velocity per direction and controller, across seeds."""
    groups = list(table["groups"])
    fig, (ah, av) = plt.subplots(1, 2, figsize=(11, 4))
    x = np.arange(len(groups))
    for ax, key, label in ((ah, "head_hits", "head hits (of the cases)"),
                           (av, "max_head_impact_velocity_mps", "max head impact velocity (m/s)")):
        med = [table["groups"][g][key]["median"] for g in groups]
        lo = [table["groups"][g][key]["min"] for g in groups]
        hi = [table["groups"][g][key]["max"] for g in groups]
        med_a = np.array([np.nan if v is None else v for v in med], dtype=float)
        err = np.array([[m - (l if l is not None else m) for m, l in zip(med_a, lo)],
                        [(h if h is not None else m) - m for m, h in zip(med_a, hi)]], dtype=float)
        ax.bar(x, med_a, yerr=err, capsize=6, color=CONTROLLER)
        ax.set_xticks(x, [f"{g} ({table['groups'][g]['seeds']} seeds)" for g in groups], rotation=20, ha="right")
        ax.set_ylabel(label)
        ax.grid(axis="y", alpha=0.3)
    fig.suptitle("median over seeds, bars from min to max")
    fig.tight_layout()
    return fig


CURVE_LINES = ("validation", "cases", "training")


def learning_curve_figure(curves: Sequence[tuple[str, list[dict]]], title: str | None = None,
                          lines: Sequence[str] = CURVE_LINES):
    """Head-hit rate against environment steps (left) and wall-clock (right) of one or more runs.

    Per run (one colour): the mean action on the validation falls (solid; what selects the
    shipped checkpoint, marked with a star), on the test cases (dashed, hits over the direction's
    nine, or 36 for ``direction=any``) and the
    stochastic policy on its own training falls (dotted, rolling window). ``lines`` picks which
    of the three to draw (``("validation",)`` keeps a comparison of many runs readable)."""
    unknown = set(lines) - set(CURVE_LINES)
    if unknown or not lines:
        raise ValueError(f"unknown curve lines {sorted(unknown) or list(lines)}; valid choices: {list(CURVE_LINES)}")
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2), sharey=True)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, (label, rows) in enumerate(curves):
        colour = colours[k % len(colours)]
        for ax, key, scale in ((axes[0], "env_steps", 1e-3), (axes[1], "wall_clock_s", 1 / 60)):
            x = np.array([r[key] for r in rows], float) * scale
            if "validation" in lines:
                ax.plot(x, [r["validation_head_hit_rate"] for r in rows], "-", color=colour, label=f"{label}: validation falls")
            if "cases" in lines:
                cases = rows[-1]["test_cases"] if rows else 9
                ax.plot(x, [r["test_head_hits"] / r["test_cases"] for r in rows], "--", color=colour, alpha=0.8,
                        label=f"{label}: {'nine' if cases == 9 else cases} test cases")
            if "training" in lines:
                train = [np.nan if r["train_head_hit_rate"] is None else r["train_head_hit_rate"] for r in rows]
                ax.plot(x, train, ":", color=colour, alpha=0.8, label=f"{label}: training falls (stochastic)")
            chosen = [i for i, r in enumerate(rows) if r.get("best")]
            if chosen and "validation" in lines:
                i = chosen[-1]
                ax.plot([x[i]], [rows[i]["validation_head_hit_rate"]], "*", color=colour, markersize=13)
    axes[0].set_xlabel("environment steps (thousands)")
    axes[1].set_xlabel("training wall-clock (minutes)")
    axes[0].set_ylabel("head-hit rate")
    for ax in axes:
        ax.set_ylim(-0.03, 1.03)
        ax.grid(alpha=0.3)
    axes[1].legend(fontsize=7, loc="upper right")
    fig.suptitle(title or "learning curve (star: the validation-selected checkpoint)")
    fig.tight_layout()
    return fig


def save(fig, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def evaluation_figures(results: dict, out_dir: str | Path, case: str | None = None) -> list[Path]:
    """All figures of a nine-case evaluation into ``out_dir``; returns their paths."""
    out_dir = Path(out_dir)
    case = case or next(iter(results["cases"]))
    paths = [save(case_impacts(results, case), out_dir / f"impacts_{case}.png"),
             save(category_impacts(results), out_dir / "impacts_by_category.png")]
    if "timeseries" in results["cases"][case]:
        paths.append(save(torque_traces(results, case), out_dir / f"torques_{case}.png"))
    if all("rubric" in c for c in results["cases"].values()):
        paths.append(save(rubric_figure(results), out_dir / "rubric.png"))
    return paths


def main(argv: Sequence[str] | None = None) -> None:
    """``python -m safefall.reporting.plots learning-curve OUT.png CURVE.json [CURVE.json ...] [--title T]
    [--lines validation cases training] [--labels A B ...]``: the learning curves of several runs (their
    ``curve.json``, labelled by file or folder name unless ``--labels`` names them)."""
    import argparse
    import json

    parser = argparse.ArgumentParser(prog="python -m safefall.reporting.plots", description=main.__doc__)
    sub = parser.add_subparsers(dest="figure", required=True)
    lc = sub.add_parser("learning-curve", help="head-hit rates of runs against steps and wall-clock")
    lc.add_argument("out", type=Path)
    lc.add_argument("curves", type=Path, nargs="+", help="curve.json files (or run directories holding one)")
    lc.add_argument("--title", default=None)
    lc.add_argument("--lines", nargs="+", choices=CURVE_LINES, default=list(CURVE_LINES),
                    help="which head-hit rates to draw per run (default: all three)")
    lc.add_argument("--labels", nargs="+", default=None, help="one legend label per curve")
    args = parser.parse_args(argv)
    if args.labels is not None and len(args.labels) != len(args.curves):
        parser.error(f"--labels names {len(args.labels)} curves but {len(args.curves)} were given")
    curves = []
    for k, path in enumerate(args.curves):
        file = path / "curve.json" if path.is_dir() else path
        if not file.is_file():
            parser.error(f"no curve.json at {path}")
        label = file.parent.name if file.name == "curve.json" else file.stem
        curves.append((args.labels[k] if args.labels else label, json.loads(file.read_text())["curve"]))
    print(save(learning_curve_figure(curves, args.title, args.lines), args.out))


if __name__ == "__main__":
    main()
