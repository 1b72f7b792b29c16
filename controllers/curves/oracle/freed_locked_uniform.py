import numpy as np, torch
torch.set_num_threads(1)
from omegaconf import OmegaConf
from safefall.api import env_config
from safefall.config import ControllerConfig
from safefall.reporting.evaluate import make_controller, run_falls
from safefall.reporting.validation import validation_falls, arms_back
cfg = env_config()
for direction in ("forward", "backward"):
    falls = validation_falls(direction, cfg.falls, 256, 20240)
    for name in ("freed", "locked"):
        ctl = make_controller(OmegaConf.create({"controller": OmegaConf.structured(ControllerConfig(name=name))}))
        res, _ = run_falls(cfg, ctl, falls, control_hz=100.0, substeps=2, seed=20240)
        hits = np.array([res[f.name]["head_hit"] for f in falls])
        ab = np.array([arms_back(f) for f in falls])
        bins = [(0, .25), (.25, .5), (.5, .75), (.75, 1.01)]
        print(direction, name, f"{hits.mean():.3f}", [f"{hits[(ab>=lo)&(ab<hi)].mean():.2f}" for lo, hi in bins], flush=True)
