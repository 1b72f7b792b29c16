"""Evaluations beyond the nine cases: the generalisation sweep (section 4.2, Figures 5.15/5.16),
input-noise robustness (Appendix A) and the multi-seed summary of a multirun.

All falls of a sweep run as one batched env (or a few, ``batch``), with one batched policy call
per control step, at the test rate.
"""

from __future__ import annotations

import csv
import json
import multiprocessing
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from safefall.reporting.evaluate import Controller, run_falls, summary
from safefall.learning.factory import fall_input_scale
from safefall.simulation.falls import FallsConfig, FallSpec, arm_pose, degrees_off, test_cases
from safefall.config import as_dataclass


def sweep_falls(cfg: Any) -> tuple[list[FallSpec], dict[str, Any]]:
    """Fall directions every ``step_deg`` over 360 deg, ``strengths`` increasingly hard falls
    (tilt, speed and rotation grow together from the given start by the given step) and the arm
    poses: 72 x 8 x 3 = 1,728 falls by default, each at 80 kg."""
    g = cfg.generalise
    directions = np.arange(0.0, 360.0, float(g.step_deg))
    k = np.arange(int(g.strengths))
    tilts = g.tilt_deg[0] + g.tilt_deg[1] * k
    speeds = g.velocity_mps[0] + g.velocity_mps[1] * k
    omegas = g.angular_velocity_radps[0] + g.angular_velocity_radps[1] * k
    falls = []
    for pose in g.arm_poses:
        arms = arm_pose(pose)
        for s in k:
            for d_i, d in enumerate(directions):
                falls.append(FallSpec(f"{pose}/{int(s)}/{d_i}", float(d), float(tilts[s]), float(speeds[s]),
                                      float(omegas[s]), float(g.mass_kg), arms))
    grid = {"directions_deg": directions.tolist(), "tilts_deg": tilts.tolist(), "velocities_mps": speeds.tolist(),
            "angular_velocities_radps": omegas.tolist(), "arm_poses": list(g.arm_poses)}
    return falls, grid


_WORK: dict[str, Any] = {}  # what forked sweep workers inherit (controller, configuration)


def _run_chunk(falls: list[FallSpec]) -> dict[str, dict]:
    """One worker's share of a sweep, in batches of ``generalise.batch`` falls."""
    import torch

    torch.set_num_threads(1)
    cfg, controller = _WORK["cfg"], _WORK["controller"]
    batch = int(cfg.generalise.batch) or len(falls)
    cases: dict[str, dict] = {}
    for start in range(0, len(falls), batch):
        part, _ = run_falls(controller.env_cfg or cfg.env, controller, falls[start:start + batch],
                            control_hz=cfg.task.control_hz, substeps=cfg.task.substeps, seed=cfg.seed,
                            device="cpu")
        cases.update(part)
    return cases


def run_sweep(cfg: Any, controller: Controller, falls: list[FallSpec]) -> dict[str, dict]:
    """All falls, split over ``generalise.workers`` forked processes (each one batched env per
    chunk, one thread): the per-fall Python work of the env holds the GIL, processes do not share it."""
    workers = int(cfg.generalise.workers) or (os.cpu_count() or 1)
    workers = max(1, min(workers, len(falls)))
    _WORK.update(cfg=cfg, controller=controller)
    try:
        if workers == 1:
            return _run_chunk(falls)
        chunks = [falls[k::workers] for k in range(workers)]
        with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("fork")) as pool:
            cases: dict[str, dict] = {}
            for part in pool.map(_run_chunk, chunks):
                cases.update(part)
        return cases
    finally:
        _WORK.clear()


def generalise(cfg: Any, controller: Controller) -> dict[str, Any]:
    """Max head impact force and velocity of every sweep fall for one controller."""
    falls, grid = sweep_falls(cfg)
    t = time.perf_counter()
    cases = run_sweep(cfg, controller, falls)
    wall = time.perf_counter() - t
    rows = []
    for f in falls:
        pose, strength, d_i = f.name.split("/")
        head = cases[f.name]["bodies"]["head"]
        rows.append({"arms": pose, "strength": int(strength), "direction_index": int(d_i),
                     "direction_deg": f.direction_deg, "tilt_deg": f.tilt_deg, "velocity_mps": f.velocity_mps,
                     "angular_velocity_radps": f.angular_velocity_radps, "head_hit": head["hit"],
                     "head_max_force_N": head["max_force_N"],
                     "head_impact_velocity_mps": head["impact_velocity_mps"] or 0.0,
                     "head_hic15": head["hic15"], "head_peak_acceleration_g": head["peak_acceleration_g"]})
    hits = sum(r["head_hit"] for r in rows)
    return {**controller.record(), "control_hz": float(cfg.task.control_hz), **grid, "falls": rows,
            "summary": {"falls": len(rows), "head_hits": hits, "head_hit_rate": hits / len(rows)},
            "wall_clock_s": wall}


def write_sweep(sweep: dict[str, Any], out_dir: Path, name: str) -> None:
    from safefall.checkpoint import write_json_atomic

    write_json_atomic(out_dir / f"{name}.json", sweep)
    with open(out_dir / f"{name}.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(sweep["falls"][0]))
        writer.writeheader()
        writer.writerows(sweep["falls"])


def noise_robustness(cfg: Any, controller: Controller) -> dict[str, Any]:
    """Appendix A with K draws instead of one: the nine cases under ``noise.draws`` independent
    draws of 2 % Gaussian input noise, all 9 x K falls in one batched env. Per case and impact
    figure: the noise-free value and the mean, min and max over the draws."""
    from omegaconf import OmegaConf

    if controller.routes:  # its controllers run in envs of their own, each with its own input scale
        raise ValueError(f"task=noise adds input noise in one env; this controller routes {list(controller.routes)} falls "
                         "to controllers with envs of their own (controller.route): run task=noise on each of them")
    draws = int(cfg.noise.draws)
    cases = test_cases(cfg.direction.name, as_dataclass(FallsConfig, cfg.env.falls))
    env_cfg = OmegaConf.merge(controller.env_cfg or cfg.env, {"input_noise": float(cfg.noise.fraction)})
    scale = fall_input_scale(env_cfg, cache_dir=cfg.train.probe_cache_dir)
    noisy_falls = [replace(c, name=f"{c.name}#{k}") for k in range(draws) for c in cases]
    noisy, _ = run_falls(env_cfg, controller, noisy_falls, control_hz=cfg.task.control_hz,
                         substeps=cfg.task.substeps, seed=cfg.seed, device=cfg.device, input_scale=scale)
    clean_cfg = OmegaConf.merge(env_cfg, {"input_noise": 0.0})
    clean, _ = run_falls(clean_cfg, controller, cases, control_hz=cfg.task.control_hz,
                         substeps=cfg.task.substeps, seed=cfg.seed, device=cfg.device)
    out = {}
    for c in cases:
        runs = [noisy[f"{c.name}#{k}"] for k in range(draws)]
        entry = {"noise_free": clean[c.name]["categories"], "head_hits": sum(r["head_hit"] for r in runs),
                 "draws": draws, "categories": {}}
        for cat in clean[c.name]["categories"]:
            forces = np.array([r["categories"][cat]["max_force_N"] for r in runs])
            vels = np.array([r["categories"][cat]["impact_velocity_mps"] or 0.0 for r in runs])
            entry["categories"][cat] = {
                "hit_rate": float(np.mean([r["categories"][cat]["hit"] for r in runs])),
                "max_force_N": {"mean": float(forces.mean()), "min": float(forces.min()), "max": float(forces.max())},
                "impact_velocity_mps": {"mean": float(vels.mean()), "min": float(vels.min()), "max": float(vels.max())},
            }
        out[c.name] = entry
    return {**controller.record(), "direction": cfg.direction.name, "noise_fraction": float(cfg.noise.fraction),
            "draws": draws, "cases": out, "noise_free_summary": summary(clean)}


def torso_waist_above_baseline(results: dict[str, Any]) -> int | None:
    """Cases whose torso/waist impact force exceeds the baseline's on the same fall (issue 5's bar:
    "torso/waist impact below the locked baseline in every case"); None without a baseline."""
    base = results.get("baseline", {}).get("cases")
    if not base:
        return None
    force = lambda case: case["categories"]["torso_waist"]["max_force_N"]  # noqa: E731
    return sum(force(c) > force(base[name]) for name, c in results["cases"].items() if name in base)


def seed_table(root: str | Path) -> dict[str, Any]:
    """Every ``results.json`` under a multirun directory, grouped by (controller, direction):
    median, min and max over seeds of head hits, max head impact velocity, the number of cases
    with more torso/waist impact force than the baseline and the selected checkpoint's validation score."""
    groups: dict[str, dict[str, list]] = {}
    for path in sorted(Path(root).rglob("results.json")):
        r = json.loads(path.read_text())
        if "cases" not in r or "summary" not in r:
            continue
        key = f"{r['controller']} {r['direction']}"
        g = groups.setdefault(key, {"head_hits": [], "max_head_impact_velocity_mps": [],
                                    "torso_waist_above_baseline": [], "validation_head_hit_rate": [], "runs": []})
        g["head_hits"].append(r["summary"]["head_hits"])
        g["max_head_impact_velocity_mps"].append(r["summary"]["max_head_impact_velocity_mps"])
        g["torso_waist_above_baseline"].append(torso_waist_above_baseline(r))
        # the training run's validation score of the checkpoint it kept (train.selected), if trained here
        g["validation_head_hit_rate"].append(((r.get("train") or {}).get("selected") or {}).get("validation_head_hit_rate"))
        g["runs"].append(str(path.parent))
    if not groups:
        raise FileNotFoundError(f"no results.json with test cases under {root}")

    def stats(values: list) -> dict[str, Any]:
        v = [x for x in values if x is not None]
        if not v:
            return {"median": None, "min": None, "max": None}
        return {"median": float(np.median(v)), "min": float(min(v)), "max": float(max(v))}

    return {"root": str(root), "groups": {k: {"seeds": len(g["runs"]), "head_hits": stats(g["head_hits"]),
                                              "max_head_impact_velocity_mps": stats(g["max_head_impact_velocity_mps"]),
                                              "torso_waist_above_baseline": stats(g["torso_waist_above_baseline"]),
                                              "validation_head_hit_rate": stats(g["validation_head_hit_rate"]),
                                              "runs": g["runs"]} for k, g in groups.items()}}


def format_seed_table(table: dict[str, Any]) -> str:
    def f(s, fmt):
        return "-" if s["median"] is None else f"{fmt.format(s['median'])} [{fmt.format(s['min'])}, {fmt.format(s['max'])}]"
    lines = [f"{'controller direction':24s} {'seeds':>5s}  {'head hits median [min, max]':>28s}  "
             f"{'max head v m/s median [min, max]':>34s}  {'torso/waist > baseline':>22s}  {'validation rate':>22s}"]
    for k, g in table["groups"].items():
        lines.append(f"{k:24s} {g['seeds']:5d}  {f(g['head_hits'], '{:.0f}'):>28s}  "
                     f"{f(g['max_head_impact_velocity_mps'], '{:.2f}'):>34s}  "
                     f"{f(g['torso_waist_above_baseline'], '{:.0f}'):>22s}  "
                     f"{f(g['validation_head_hit_rate'], '{:.2f}'):>22s}")
    return "\n".join(lines)


def off_axis_head_hits(sweep: dict[str, Any], axis_deg: float, bin_deg: float = 15.0) -> dict[str, dict[int, float]]:
    """Head-hit rate of a generalisation sweep by angle off the trained fall axis, per arm pose.

    The thesis reads its polar plots this way (5.3: forward "similar ... up to about 60 deg from
    the forward direction", backward "up to about 45 deg"); bins are ``[k * bin_deg, (k + 1) * bin_deg)``
    of the absolute offset, 0-180 deg, both sides of the axis pooled."""
    rates: dict[str, dict[int, list[bool]]] = {}
    for f in sweep["falls"]:
        off = degrees_off(f["direction_deg"], axis_deg)
        b = int(min(off, 180.0 - 1e-9) // bin_deg * bin_deg)
        rates.setdefault(f["arms"], {}).setdefault(b, []).append(bool(f["head_hit"]))
    return {arms: {b: sum(v) / len(v) for b, v in sorted(bins.items())} for arms, bins in rates.items()}


def format_off_axis(table: dict[str, dict[int, float]]) -> str:
    bins = sorted({b for row in table.values() for b in row})
    lines = ["head-hit rate by angle off the fall axis (deg, bin start)",
             f"{'arms':6s}" + "".join(f"{b:>6d}" for b in bins)]
    for arms, row in table.items():
        lines.append(f"{arms:6s}" + "".join(f"{row[b]:6.2f}" if b in row else f"{'-':>6s}" for b in bins))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    """``python -m safefall.reporting.sweeps off-axis SWEEP.json DIRECTION [--bin-deg 15]``: a stored
    generalisation sweep's head-hit rate by angle off the direction's fall axis, per arm pose."""
    import argparse

    from safefall.simulation.falls import DIRECTION_CHOICES, direction_axis

    parser = argparse.ArgumentParser(prog="python -m safefall.reporting.sweeps", description=main.__doc__)
    sub = parser.add_subparsers(dest="table", required=True)
    oa = sub.add_parser("off-axis", help="head-hit rate by angle off the fall axis")
    oa.add_argument("sweep", type=Path, help="a generalise_<controller>.json")
    oa.add_argument("direction", choices=DIRECTION_CHOICES)
    oa.add_argument("--bin-deg", type=float, default=15.0)
    args = parser.parse_args(argv)
    if not args.sweep.is_file():
        parser.error(f"no sweep at {args.sweep}")
    sweep = json.loads(args.sweep.read_text())
    print(f"{sweep['controller']}, {args.direction} axis ({direction_axis(args.direction):g} deg)")
    print(format_off_axis(off_axis_head_hits(sweep, direction_axis(args.direction), args.bin_deg)))


if __name__ == "__main__":
    main()
