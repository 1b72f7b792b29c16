"""(docs/experiments.md, "Backward: set-point actions") Set-points + action filter: measure the pull away from the initial pose in the first
100 ms when the policy asks to hold the initial pose. setpoint-filter-pull.txt: measured at 4a036dd, when the filter started each fall at
zero (= mid-range targets); setpoint-filter-pull-fixed.txt: since the filter starts at the initial pose's targets (FallEnv.hold_actions)."""
import mujoco
import numpy as np, torch
from safefall.api import make_env
for cutoff in (4.8, 30.0, 1e6):
    devs = []
    for seed in range(8):
        env = make_env("backward", num_envs=1, seed=seed, **{"setpoint.enabled": True, "lowpass_cutoff_hz": cutoff})
        td = env.reset()
        base = env.base_env
        h = base.humanoid
        q0 = base.datas[0].qpos[h.actuated_qpos].copy()
        a0 = base.servo.actions(q0, 0)  # the action that holds the initial pose
        dmax = np.zeros_like(q0)
        for k in range(10):
            td["action"] = torch.tensor(a0, dtype=torch.float32)[None]
            td = env.step(td)["next"]
            q = base.datas[0].qpos[h.actuated_qpos]
            dmax = np.maximum(dmax, np.abs(q - q0))
        devs.append(np.degrees(dmax))
    devs = np.array(devs)
    print("joints:", [mujoco.mj_id2name(base.models[0], mujoco.mjtObj.mjOBJ_ACTUATOR, i) for i in range(base.models[0].nu)]) if cutoff == 4.8 else None
    print(f"cutoff {cutoff:g} Hz: largest pull off the initial pose in 100 ms, deg, mean over 8 falls per joint:",
          np.round(devs.mean(0), 1), "max", round(devs.max(), 1))
