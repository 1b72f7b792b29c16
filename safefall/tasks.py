"""The jobs ``run.py`` dispatches to, by ``task.name``."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from safefall.checkpoint import CheckpointError, write_json_atomic
from safefall.config import ConfigError, validate
from safefall.evaluate import evaluate, format_table
from safefall.falls import FallFileError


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


def run_task(cfg: DictConfig) -> None:
    try:
        validate(cfg)
    except ConfigError as err:
        sys.exit(f"safefall: configuration error: {err}")
    set_threads(cfg)
    torch.manual_seed(cfg.seed)
    try:
        if cfg.task.name == "evaluate":
            results = evaluate(cfg)
            out = run_dir() / "results.json"
            write_json_atomic(out, results)
            print(format_table(results))
            print(f"results written to {out}")
        elif cfg.task.name == "train":
            from safefall.train import train

            directory = run_dir()
            train(cfg, directory)
            print(f"run directory: {directory}")
    except FallFileError as err:
        sys.exit(f"safefall: bad fall file: {err}")
    except CheckpointError as err:
        sys.exit(f"safefall: checkpoint error: {err}")
