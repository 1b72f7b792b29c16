"""Shared helpers: real MuJoCo, small sizes."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before anything imports mujoco

from pathlib import Path  # noqa: E402

import pytest  # noqa: E402
from hydra import compose, initialize_config_dir  # noqa: E402

from safefall.config import register_configs  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
register_configs()


def lowpass_cutoff_hz(env) -> float:
    """The action filter's cut-off of a TorchRL fall env (``make_env``'s ``TransformedEnv``)."""
    from safefall.simulation.transforms import ActionLowPass

    return next(t for t in env.transform if isinstance(t, ActionLowPass)).cutoff_hz


@pytest.fixture
def make_cfg():
    """Compose the project's Hydra config with overrides, as run.py would."""
    def _make(*overrides: str):
        with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
            return compose(config_name="config", overrides=list(overrides))
    return _make
