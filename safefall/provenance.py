"""Where a run ran: the machine and software that trained it, one record per start and resume.

A seed reproduces bit for bit on one machine, not across the project's machines: the same
command on another session's machine trained another policy within 10,000 updates, with the
same code (docs/experiments.md, "A seed reproduces on one machine"). Two runs can be compared
policy for policy only where these records match; elsewhere a rerun is a fresh sample of its seed.
"""

from __future__ import annotations

import datetime
import json
import os
import platform
import subprocess
from pathlib import Path
from typing import Any

from safefall.checkpoint import write_json_atomic

FILE = "provenance.json"


def _first_cpu() -> dict[str, str]:
    """The first processor's fields of ``/proc/cpuinfo`` (Linux); empty elsewhere."""
    fields: dict[str, str] = {}
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if not line.strip():
                if fields:
                    break
                continue
            key, _, value = line.partition(":")
            fields.setdefault(key.strip(), value.strip())
    except OSError:
        pass
    return fields


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo`` on Linux, else what ``platform`` knows)."""
    return _first_cpu().get("model name") or platform.processor() or platform.machine()


def cpu_signature() -> str | None:
    """Family / model / stepping and a short hash of the instruction-set flags (Linux), which tell
    apart CPUs that share a generic model name (virtual machines often report only "AMD EPYC")."""
    import hashlib

    cpu = _first_cpu()
    if not cpu:
        return None
    flags = hashlib.sha256(cpu.get("flags", "").encode()).hexdigest()[:12]
    return f"family {cpu.get('cpu family', '?')} model {cpu.get('model', '?')} stepping {cpu.get('stepping', '?')} flags {flags}"


def git_commit(where: Path | None = None) -> str | None:
    """The checkout's commit, with ``+dirty`` if tracked files differ from it; None outside git."""
    where = where or Path(__file__).resolve().parent
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=where, capture_output=True, text=True, timeout=10)
        if head.returncode != 0:
            return None
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=where,
                               capture_output=True, text=True, timeout=10)
        return head.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return None


def machine_record(event: str) -> dict[str, Any]:
    """What decides a run's last bits: CPU and its vector path, threads, library versions, code."""
    import mujoco
    import torch
    import torchrl

    return {"event": event, "utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            "host": platform.node(), "cpu": cpu_model(), "cpu_signature": cpu_signature(), "cores": os.cpu_count(),
            "torch_cpu_capability": torch.backends.cpu.get_cpu_capability(), "torch_threads": torch.get_num_threads(),
            "python": platform.python_version(), "platform": platform.platform(), "torch": torch.__version__,
            "torchrl": torchrl.__version__, "mujoco": mujoco.__version__, "git_commit": git_commit()}


def record(run_dir: str | Path, event: str) -> list[dict[str, Any]]:
    """Append this process's record to ``run_dir/provenance.json`` (written atomically) and return
    them all. An unreadable file is kept beside as ``provenance.json.unreadable``, not lost."""
    path = Path(run_dir) / FILE
    records: list[dict[str, Any]] = []
    if path.is_file():
        try:
            records = json.loads(path.read_text())
            if not isinstance(records, list):
                raise ValueError("not a list of records")
        except (ValueError, OSError):
            path.replace(path.with_name(FILE + ".unreadable"))
            records = []
    records.append(machine_record(event))
    write_json_atomic(path, records)
    return records
