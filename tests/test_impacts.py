"""Impact measurement: hit, max force and approach speed per Table 2 part."""

import numpy as np
import pytest
import torch
from torchrl.envs.utils import step_mdp

from safefall.simulation.env import FallEnv
from safefall.simulation.falls import FallSpec, FixedFalls, arm_pose
from safefall.simulation.impacts import summarise
from safefall.simulation.model import PART_NAMES


@pytest.mark.parametrize("drop_m", [0.2, 0.5])
def test_body_dropped_from_a_known_height_hits_at_sqrt_2gh(drop_m):
    upright = FallSpec("drop", 0.0, 0.0, 0.0, 0.0, 80.0, arm_pose("mid"))
    env = FallEnv(FixedFalls([upright]), 1, control_hz=1000, substeps=1, pelvis_height_m=0.87 + drop_m)
    td = env.reset()
    m, d = env.models[0], env.datas[0]
    feet = [m.geom(g).id for g in ("foot1_right", "foot2_right", "foot1_left", "foot2_left")]
    gap = min(d.geom_xpos[g, 2] - m.geom_size[g, 0] for g in feet)
    for _ in range(int(1000 * np.sqrt(2 * gap / 9.81)) + 30):
        td = step_mdp(env.step(td.set("action", torch.zeros(1, 8))))
    foot = PART_NAMES.index("foot")
    rec = env.impacts
    assert rec.hit[0, foot]
    assert rec.impact_velocity[0, foot] == pytest.approx(np.sqrt(2 * 9.81 * gap), rel=0.02)
    assert rec.first_contact_s[0, foot] == pytest.approx(np.sqrt(2 * gap / 9.81), abs=0.003)
    assert rec.max_force[0, foot] > 80 * 9.81  # the landing outweighs standing still
    assert not rec.hit[0, PART_NAMES.index("head")]


def test_summary_reports_parts_and_categories():
    p = len(PART_NAMES)
    force, vel, hit, t = np.zeros(p), np.zeros(p), np.zeros(p, bool), np.full(p, np.nan)
    for name, f, v, when in (("knee", 900.0, 1.5, 0.30), ("hand", 400.0, 2.5, 0.45), ("head", 0.0, 0.0, np.nan)):
        i = PART_NAMES.index(name)
        force[i], vel[i], hit[i], t[i] = f, v, f > 0, when
    s = summarise(force, vel, hit, t)
    assert s["head_hit"] is False and s["bodies"]["head"]["impact_velocity_mps"] is None
    cat = s["categories"]["shins_knees_lower_arms"]
    assert cat["hit"] and cat["max_force_N"] == 900.0
    assert cat["impact_velocity_mps"] == 1.5  # the first of its parts to touch: the knee
    assert s["categories"]["torso_waist"] == {"hit": False, "max_force_N": 0.0, "impact_velocity_mps": None,
                                              "first_contact_s": None}
