"""Checkpoints: written atomically (write, then rename), read with ``weights_only=True``.

A checkpoint that is missing or unreadable raises :class:`CheckpointError` naming the file and
what to do; nothing is overwritten before the new file is complete.
"""

from __future__ import annotations

import json
import os
import re
import tempfile
from pathlib import Path
from typing import Any, Callable

import torch


class CheckpointError(RuntimeError):
    """A checkpoint could not be found or read."""


def write_atomic(path: str | Path, write: Callable[[str], None]) -> Path:
    """Let ``write`` fill a temporary file beside ``path``, then rename it over ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        write(tmp)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp's 0600 would leave results unreadable to other users
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def save_atomic(obj: Any, path: str | Path) -> Path:
    return write_atomic(path, lambda tmp: torch.save(obj, tmp))


_NUMBER_LIST = re.compile(r"\[\s*(-?[\d.eE+-]+(?:,\s*-?[\d.eE+-]+)*)\s*\]")


def dumps(data: Any) -> str:
    """Indented JSON with lists of numbers on one line (time series stay readable and small)."""
    return _NUMBER_LIST.sub(lambda m: "[" + ", ".join(x.strip() for x in m.group(1).split(",")) + "]",
                            json.dumps(data, indent=2))


def write_json_atomic(path: str | Path, data: Any) -> Path:
    return write_atomic(path, lambda tmp: Path(tmp).write_text(dumps(data)))


def training_checkpoint(source: str | Path) -> Path:
    """A run's training checkpoint: ``checkpoints/last.pt`` of a run directory, or the file given."""
    path = Path(source)
    return path / "checkpoints" / "last.pt" if path.is_dir() else path


def policy_file(source: str | Path) -> Path:
    """A controller's policy: ``policy.pt`` of a run directory or controller folder, or the file given."""
    path = Path(source)
    return path / "policy.pt" if path.is_dir() else path


def load(path: str | Path, map_location: str | torch.device = "cpu") -> Any:
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint not found: {path}")
    try:
        return torch.load(path, map_location=map_location, weights_only=True)
    except Exception as err:  # torch raises several types for truncated or foreign files
        raise CheckpointError(f"checkpoint {path} is corrupt or not a safefall checkpoint ({type(err).__name__}); "
                              "delete it to start over, or point to another one") from None
