"""Weights & Biases logging (offline by default) and the terminal progress bar.

One W&B run per job, named by direction and seed, grouped per multirun (the sweep directory),
with the resolved config. ``wandb.mode=online`` syncs, ``wandb.mode=disabled`` skips W&B.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from omegaconf import OmegaConf


def run_name(cfg: Any) -> str:
    what = cfg.direction.name if cfg.env.kind == "fall" else cfg.env.id
    return f"{what}-seed{cfg.seed}"


def sweep_group(cfg: Any) -> str | None:
    """The multirun a job belongs to: the sweep directory's name (None for a single run)."""
    if cfg.wandb.group:
        return cfg.wandb.group
    try:
        from hydra.core.hydra_config import HydraConfig
        from hydra.types import RunMode

        hc = HydraConfig.get()
        if hc.mode == RunMode.MULTIRUN:
            return f"{hc.job.name}-{Path(hc.sweep.dir).name}"
    except (ValueError, ImportError):
        pass
    return None


class Logger:
    """Thin wrapper so the training loop does not care whether W&B is on."""

    def __init__(self, cfg: Any, run_dir: Path, resume_id: str | None = None, name: str | None = None):
        self.run = None
        self.run_id = resume_id
        if cfg.wandb.mode == "disabled":
            return
        import wandb

        self.run = wandb.init(
            project=cfg.wandb.project, entity=cfg.wandb.entity, group=sweep_group(cfg), name=name or run_name(cfg),
            tags=list(cfg.wandb.tags), config=OmegaConf.to_container(cfg, resolve=True), mode=cfg.wandb.mode,
            dir=str(run_dir), id=resume_id, resume="allow" if resume_id else None, reinit="finish_previous",
        )
        self.run_id = self.run.id

    def log(self, metrics: dict[str, float], step: int) -> None:
        if self.run is not None:
            self.run.log(metrics, step=step)

    def log_evaluation(self, results: dict[str, Any], step: int, figures: list[Path] = ()) -> None:
        """The nine-case evaluation as a W&B table (one row per case), summary numbers and figures."""
        if self.run is None:
            return
        import wandb

        columns = ["case", "head_hit", "head_impact_velocity_mps", "head_max_force_N", "torso_waist_max_force_N",
                   "pelvis_thighs_upper_arms_max_force_N", "shins_knees_lower_arms_max_force_N"]
        table = wandb.Table(columns=columns)
        for name, case in results["cases"].items():
            cat = case["categories"]
            table.add_data(name, case["head_hit"], case["bodies"]["head"]["impact_velocity_mps"],
                           cat["head"]["max_force_N"], cat["torso_waist"]["max_force_N"],
                           cat["pelvis_thighs_upper_arms"]["max_force_N"], cat["shins_knees_lower_arms"]["max_force_N"])
        s = results["summary"]
        logged = {"eval/test_cases": table, "eval/head_hits": s["head_hits"],
                  "eval/max_head_impact_velocity_mps": s["max_head_impact_velocity_mps"] or 0.0}
        logged.update({f"eval/figures/{Path(f).stem}": wandb.Image(str(f)) for f in figures})
        self.run.log(logged, step=step)

    def finish(self) -> None:
        if self.run is not None:
            self.run.finish()


class Progress:
    """A tqdm bar over environment steps with steps/s, ETA and the rolling head-hit rate."""

    def __init__(self, total: int, initial: int = 0, enabled: bool = True):
        self.bar = None
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=initial, unit="step", dynamic_ncols=True, file=sys.stderr,
                            smoothing=0.05)

    def update(self, n: int, window: dict) -> None:
        if self.bar is None:
            return
        self.bar.update(n)
        if window.get("head_hit"):
            self.bar.set_postfix(head_hit=f"{sum(window['head_hit']) / len(window['head_hit']):.2f}", refresh=False)

    def write(self, line: str) -> None:
        if self.bar is not None:
            self.bar.write(line, file=sys.stdout)
        else:
            print(line, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
