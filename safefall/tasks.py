"""The jobs ``run.py`` dispatches to, by ``task.name``."""

from __future__ import annotations

import sys
from pathlib import Path

import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from safefall.config import ConfigError, validate
from safefall.evaluate import evaluate, format_table, write_json_atomic
from safefall.falls import FallFileError


def run_dir() -> Path:
    """The Hydra run (or multirun job) directory; the working directory outside Hydra."""
    try:
        return Path(HydraConfig.get().runtime.output_dir)
    except ValueError:
        return Path.cwd()


def run_task(cfg: DictConfig) -> None:
    try:
        validate(cfg)
    except ConfigError as err:
        sys.exit(f"safefall: configuration error: {err}")
    torch.manual_seed(cfg.seed)
    if cfg.task.name == "evaluate":
        try:
            results = evaluate(cfg)
        except FallFileError as err:
            sys.exit(f"safefall: bad fall file: {err}")
        out = run_dir() / "results.json"
        write_json_atomic(out, results)
        print(format_table(results))
        print(f"results written to {out}")
