"""The jobs ``run.py`` dispatches to, by ``task.name``."""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any

import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from safefall.checkpoint import CheckpointError, write_json_atomic
from safefall.config import ConfigError, validate
from safefall.reporting.evaluate import evaluate, format_table, make_controller, run_baseline
from safefall.simulation.falls import FallFileError


def run_dir() -> Path:
    """The Hydra run (or multirun job) directory; the working directory outside Hydra."""
    try:
        return Path(HydraConfig.get().runtime.output_dir)
    except ValueError:
        return Path.cwd()


def parallel_jobs() -> int:
    """How many jobs of this multirun share the machine (joblib's n_jobs; 1 otherwise)."""
    try:
        launcher = HydraConfig.get().launcher
    except ValueError:
        return 1
    n = launcher.get("n_jobs", 1) if "joblib" in str(launcher.get("_target_", "")) else 1
    cores = os.cpu_count() or 1
    return cores if n is None or n < 0 else max(1, int(n))


def set_threads(cfg: DictConfig) -> int:
    """Torch threads for this job: ``threads`` or the cores divided among parallel jobs."""
    threads = int(cfg.threads) or max(1, (os.cpu_count() or 1) // parallel_jobs())
    torch.set_num_threads(threads)
    return threads


def _baseline(cfg: DictConfig):
    if not cfg.get("baseline") or (cfg.baseline == cfg.controller.name and not cfg.controller.get("route")):
        return None
    return run_baseline(cfg)


def task_evaluate(cfg: DictConfig, out: Path) -> dict[str, Any]:
    from safefall.learning.logger import Logger
    from safefall.reporting.plots import evaluation_figures

    results = evaluate(cfg)
    write_json_atomic(out / "results.json", results)
    figures = evaluation_figures(results, out / "figures")
    print(format_table(results))
    logger = Logger(cfg, out, name=f"evaluate-{results['controller']}-{results['direction']}")
    logger.log_evaluation(results, step=0, figures=figures)
    logger.finish()
    print(f"results and figures written to {out}")
    return results


def task_generalise(cfg: DictConfig, out: Path) -> None:
    from safefall.reporting.plots import polar_head_impact, save
    from safefall.simulation.falls import direction_axis
    from safefall.reporting.sweeps import format_off_axis, generalise, off_axis_head_hits, write_sweep

    controllers = [make_controller(cfg)]
    if cfg.generalise.baseline and (b := _baseline(cfg)) is not None:
        controllers.append(b)
    sweeps = []
    for controller in controllers:
        sweep = generalise(cfg, controller)
        if controller.name == "policy":  # which policy: reports name it by its folder, not by where the sweep went
            sweep["checkpoint"] = str(Path(cfg.checkpoint).resolve())
        sweeps.append(sweep)
        name = f"generalise_{controller.label}"
        write_sweep(sweep, out, name)
        for quantity in ("head_max_force_N", "head_impact_velocity_mps"):
            save(polar_head_impact(sweep, quantity), out / "figures" / f"{name}_{quantity}.png")
        s = sweep["summary"]
        print(f"{controller.label}: {s['falls']} falls at {sweep['control_hz']:g} Hz in {sweep['wall_clock_s']:.1f} s; "
              f"head hits {s['head_hits']} ({s['head_hit_rate']:.0%})")
        print(format_off_axis(off_axis_head_hits(sweep, direction_axis(cfg.direction.name))))
    if len(sweeps) == 2:  # the fall-direction report: the controller against the baseline all the way round
        from safefall.reporting.directions import compare, format_report, polar_figure

        report = compare(*sweeps)
        write_json_atomic(out / "directions.json", report)
        save(polar_figure(report), out / "figures" / "directions.png")
        print(format_report(report))
    print(f"sweep written to {out}")


def task_noise(cfg: DictConfig, out: Path) -> None:
    from safefall.reporting.sweeps import noise_robustness

    result = noise_robustness(cfg, make_controller(cfg))
    write_json_atomic(out / "noise.json", result)
    print(f"{result['controller']} {result['direction']}: {result['draws']} draws of "
          f"{result['noise_fraction']:.0%} input noise")
    print(f"{'case':6s} {'head hits':>10s} {'head v mean [min, max] m/s':>30s} {'noise-free':>10s}")
    for name, c in result["cases"].items():
        v = c["categories"]["head"]["impact_velocity_mps"]
        clean = c["noise_free"]["head"]["impact_velocity_mps"]
        print(f"{name:6s} {c['head_hits']:>4d} of {c['draws']:<3d} {v['mean']:>10.2f} [{v['min']:.2f}, {v['max']:.2f}]"
              f" {'-' if clean is None else f'{clean:.2f}':>12s}")
    print(f"written to {out / 'noise.json'}")


def task_summarise(cfg: DictConfig, out: Path) -> None:
    from safefall.reporting.plots import save, seed_summary
    from safefall.reporting.sweeps import format_seed_table, seed_table

    table = seed_table(cfg.summary_dir)
    write_json_atomic(out / "summary.json", table)
    save(seed_summary(table), out / "figures" / "seed_summary.png")
    print(format_seed_table(table))
    print(f"summary written to {out}")


def task_render(cfg: DictConfig, out: Path) -> None:
    from safefall.reporting.evaluate import evaluation_falls
    from safefall.reporting.render import render_comparison

    falls = {f.name: f for f in evaluation_falls(cfg)}
    if cfg.render.case not in falls:
        raise ConfigError(f"render.case={cfg.render.case!r} is not a case; choose one of {list(falls)}")
    paths = render_comparison(cfg, make_controller(cfg), _baseline(cfg), falls[cfg.render.case], out / "figures")
    print("written: " + ", ".join(str(p) for p in paths))


CONF = Path(__file__).resolve().parent.parent / "conf"


def check_preset_direction(preset: str | None, direction: str, conf: Path = CONF) -> None:
    """A preset with per-direction parts (``conf/preset_direction/{preset}_{direction}.yaml``) but
    none for ``direction`` would silently train without them (the group is optional): refuse it,
    naming the directions it has. A preset with no such parts (``thesis``) is the same everywhere."""
    if not preset:
        return
    from safefall.simulation.falls import ANY, DIRECTIONS

    parts = [d for d in (*DIRECTIONS, ANY) if (conf / "preset_direction" / f"{preset}_{d}.yaml").is_file()]
    if parts and direction not in parts:
        raise ConfigError(f"preset={preset} has no part for direction={direction}; valid directions: {parts}")


def _choice(group: str) -> str | None:
    """The option Hydra composed for a config group (None outside Hydra or when none was)."""
    try:
        return HydraConfig.get().runtime.choices.get(group)
    except ValueError:
        return None


def command_line() -> list[str]:
    """This job's command-line overrides (none outside Hydra)."""
    try:
        return list(HydraConfig.get().overrides.task)
    except ValueError:
        return []


def follow_policy_direction(cfg: DictConfig, overrides: list[str]) -> DictConfig:
    """A trained policy is evaluated, swept, noise-tested and rendered on the direction it was
    trained on (its folder's config.yaml), unless ``overrides`` name one: so
    ``task=evaluate controller=policy checkpoint=controllers/backward`` runs the backward cases, and
    ``direction=forward`` beside it tests the backward policy on forward falls."""
    if cfg.task.name == "train" or cfg.controller.name != "policy" or not cfg.get("checkpoint"):
        return cfg
    if any(o.split("=", 1)[0].lstrip("+~") == "direction" for o in overrides):
        return cfg
    from safefall.config import load_run_config

    path = Path(cfg.checkpoint)
    config = (path if path.is_dir() else path.parent) / "config.yaml"
    if not config.is_file():
        return cfg
    trained = load_run_config(config).direction
    if trained.name == cfg.direction.name:
        return cfg
    print(f"direction={trained.name}: the falls {cfg.checkpoint} was trained on (name direction=... to test it on others)")
    return OmegaConf.merge(cfg, {"direction": trained})


def run_task(cfg: DictConfig) -> None:
    cfg = follow_policy_direction(cfg, command_line())
    try:
        if cfg.task.name == "train":
            check_preset_direction(_choice("preset"), str(cfg.direction.name))
        validate(cfg)
    except ConfigError as err:
        sys.exit(f"safefall: configuration error: {err}")
    set_threads(cfg)
    torch.manual_seed(cfg.seed)
    out = run_dir()
    try:
        if cfg.task.name == "train":
            from safefall.learning.train import train

            train(cfg, out)
            print(f"run directory: {out}")
        else:
            {"evaluate": task_evaluate, "generalise": task_generalise, "noise": task_noise,
             "summarise": task_summarise, "render": task_render}[cfg.task.name](cfg, out)
    except (FallFileError, CheckpointError, ConfigError, FileNotFoundError) as err:
        sys.exit(f"safefall: {type(err).__name__}: {err}")
