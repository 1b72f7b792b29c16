"""Videos and filmstrips of a fall (Figures 5.1 / 5.8), off-screen (``MUJOCO_GL=egl`` on CPU).

The controller and the baseline fall side by side from the same initial state; frames come from
MuJoCo's ``Renderer`` following the pelvis with the ``side`` camera.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import torch
from torchrl.envs.utils import step_mdp

from safefall.reporting.evaluate import Controller, sensed_directions
from safefall.learning.factory import make_environment
from safefall.simulation.falls import FallSpec, FixedFalls


@torch.no_grad()
def fall_frames(env_cfg: Any, controller: Controller, fall: FallSpec, *, control_hz: float, substeps: int,
                fps: float, width: int, height: int, camera: str) -> tuple[list[np.ndarray], list[float]]:
    """Frames of one fall at ``fps``, with their times."""
    env = make_environment(controller.runs_in(env_cfg), FixedFalls([fall]), num_envs=1, control_hz=control_hz, substeps=substeps,
                           actuation=controller.actuation, locked_stiffness=controller.stiffness,
                           locked_damping=controller.damping)
    base = env.base_env
    renderer = mujoco.Renderer(base.models[0], height, width)
    every = max(1, int(round(control_hz / fps)))
    td = env.reset()
    frames, times = [], []
    for k in range(base.max_steps + 1):
        if k % every == 0:
            renderer.update_scene(base.datas[0], camera=camera)
            frames.append(renderer.render().copy())
            times.append(float(base.datas[0].time))
        if k < base.max_steps:
            td = step_mdp(env.step(controller.policy(td)))
    renderer.close()
    env.close()
    return frames, times


def _label(frame: np.ndarray, text: str) -> np.ndarray:
    """Burn a caption into the top-left corner (matplotlib's text rendering, no extra dependency)."""
    import matplotlib.pyplot as plt

    h, w = frame.shape[:2]
    fig = plt.figure(figsize=(w / 100, h / 100), dpi=100)
    fig.figimage(frame, 0, 0)
    fig.text(0.02, 0.95, text, color="white", fontsize=11, va="top", family="monospace",
             bbox={"facecolor": "black", "alpha": 0.5, "pad": 2})
    fig.canvas.draw()
    out = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
    plt.close(fig)
    return out


def render_comparison(cfg: Any, controller: Controller, baseline: Controller | None, fall: FallSpec,
                      out_dir: Path) -> list[Path]:
    """An MP4 of the fall (controller beside baseline) and a PNG filmstrip of key frames."""
    import imageio.v2 as imageio
    import matplotlib.pyplot as plt

    r = cfg.render
    kw = dict(control_hz=cfg.task.control_hz, substeps=cfg.task.substeps, fps=r.fps, width=r.width,
              height=r.height, camera=r.camera)
    if controller.routes:  # a fall state machine: the controller this fall's start hands it to
        (controller, _), = controller.split(sensed_directions(controller.runs_in(controller.env_cfg or cfg.env), [fall]))
    runs = [(controller.name, fall_frames(controller.env_cfg or cfg.env, controller, fall, **kw))]
    if baseline is not None:
        runs.insert(0, (baseline.name, fall_frames(cfg.env, baseline, fall, **kw)))
    out_dir.mkdir(parents=True, exist_ok=True)
    video = out_dir / f"fall_{fall.name}.mp4"
    n = min(len(frames) for _, (frames, _) in runs)
    with imageio.get_writer(video, fps=r.fps, codec="libx264", quality=7, macro_block_size=8) as writer:
        for i in range(n):
            t = runs[0][1][1][i]
            writer.append_data(np.concatenate([_label(frames[i], f"{name}  t={t:.2f} s")
                                               for name, (frames, _) in runs], axis=1))
    times = list(r.filmstrip_s)
    fig, axes = plt.subplots(len(runs), len(times), figsize=(2.6 * len(times), 2.2 * len(runs)), squeeze=False)
    for row, (name, (frames, ftimes)) in enumerate(runs):
        for col, when in enumerate(times):
            i = int(np.argmin(np.abs(np.asarray(ftimes) - when)))
            axes[row, col].imshow(frames[i])
            axes[row, col].set_xticks([])
            axes[row, col].set_yticks([])
            if row == 0:
                axes[row, col].set_title(f"{ftimes[i]:.2f} s")
        axes[row, 0].set_ylabel(name)
    fig.suptitle(f"{fall.name}: {', '.join(name for name, _ in runs)}")
    fig.tight_layout()
    strip = out_dir / f"filmstrip_{fall.name}.png"
    fig.savefig(strip, dpi=100)
    plt.close(fig)
    return [video, strip]
