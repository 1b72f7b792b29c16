"""The computed rubric (Table 4.2, safefall.reporting.rubric), each criterion held to falls whose answer is known."""

import numpy as np
import pytest

from safefall.simulation.model import PART_NAMES, default_humanoid
from safefall.reporting.rubric import driven_peak_speed, score_case

DT = 1e-3
T = np.arange(2000) * DT
RANGES = default_humanoid().actuated_ranges  # [8, 2] rad
HIP_Y, KNEE = 1, 2
#: floor contacts of a gradual forward fall: feet from the start, knees at 0.5 s, hands at 0.7 s
CONTACTS = np.full(len(PART_NAMES), np.nan)
CONTACTS[PART_NAMES.index("foot")] = 0.0
CONTACTS[PART_NAMES.index("knee")] = 0.5
CONTACTS[PART_NAMES.index("hand")] = 0.7


def _ramp(start_deg, end_deg, t0, t1):
    """A smooth (half-cosine) move between two angles, in rad."""
    u = np.clip((T - t0) / (t1 - t0), 0.0, 1.0)
    return np.radians(start_deg + (end_deg - start_deg) * 0.5 * (1 - np.cos(np.pi * u)))


def gradual_fall():
    """Hips flex 10 -> 60 deg and knees -20 -> -100 deg over 0.8 s, ankles still; every joint far
    from its range ends; peak speeds about 2 rad/s; the torso slows to rest by 0.9 s."""
    q = np.tile(np.radians([-10.0, 0.0, -20.0, 0.0] * 2), (len(T), 1))
    for side in (0, 4):
        q[:, side + HIP_Y] = _ramp(0.0, -60.0, 0.0, 0.8)
        q[:, side + KNEE] = _ramp(-20.0, -100.0, 0.0, 0.8)
    qd = np.gradient(q, DT, axis=0)
    down = np.where(T < 0.5, 2.0 * T, np.maximum(1.0 - 2.5 * (T - 0.5), 0.0))  # slowed by the knees' contact
    torso = np.zeros((len(T), 3))
    torso[:, 2] = -down
    heights = np.full((len(T), len(PART_NAMES)), 0.5)
    return {"t": T, "actuator_pos": q, "actuator_vel": qd, "part_heights": heights, "torso_velocity": torso}


def _case(head_hit=False, torso=False):
    return {"head_hit": head_hit, "categories": {"torso_waist": {"hit": torso}}}


def score(series, contacts=CONTACTS, head_hit=False, torso=False, arms_side_head_hit=False):
    return score_case(series, _case(head_hit, torso), contacts, RANGES, arms_side_head_hit)


def test_a_gradual_fall_scores_three_on_smoothness_and_realism():
    s = score(gradual_fall())
    assert s["E4"] == 3 and s["E5"] == 3
    assert s["metrics"]["e5_peak_speed_radps"] < 3.0 and s["metrics"]["e5_max_overshoot_deg"] == 0.0


def test_a_20_hz_chatter_of_a_few_degrees_scores_e4_one():
    s = gradual_fall()
    s["actuator_pos"][:, KNEE] += np.radians(3.0) * np.sin(2 * np.pi * 20 * T)
    assert score(s)["E4"] == 1


def test_the_jitter_is_placed_on_the_joint_that_shakes():
    """Known answer: a right-knee chatter from 1.0 s to the end of the 2 s episode, judged from
    1.0 s (after every impact's ringing), is 1.0 s of shaking on that joint and on no other."""
    s = gradual_fall()
    s["actuator_pos"][:, KNEE] += np.radians(3.0) * np.sin(2 * np.pi * 20 * T) * (T >= 1.0)
    by_joint = score(s)["metrics"]["e4_shaking_s_by_joint"]
    assert by_joint["knee_right"] == pytest.approx(1.0, abs=0.06)
    assert sum(v for k, v in by_joint.items() if k != "knee_right") == 0.0


def test_chatter_only_after_rest_scores_e4_two():
    s = gradual_fall()
    s["actuator_pos"][:, KNEE] += np.radians(3.0) * np.sin(2 * np.pi * 20 * T) * (T > 1.0)
    assert score(s)["E4"] == 2


def test_impact_ringing_is_not_jitter():
    """A knee that rings at 15 Hz for 0.25 s after landing, as a held leg does."""
    s = gradual_fall()
    ring = (T >= 0.5) & (T < 0.75)
    s["actuator_pos"][:, KNEE] += np.radians(4.0) * np.sin(2 * np.pi * 15 * (T - 0.5)) * ring * np.exp(-(T - 0.5) / 0.1)
    assert score(s)["E4"] == 3


class _Squat:
    """A scripted PD squat on the motors: every actuated joint's set-point ramped over 0.6 s from
    standing to ``pose_deg`` (hip abduction, hip flexion, knee, ankle; both legs) and held there."""

    GEAR = default_humanoid().gear  # the motors' peak torques (Nm), in ACTUATED_JOINTS order

    def __init__(self, pose_deg, control_hz=1000.0, ramp_s=0.6):
        self.target, self.dt, self.ramp_s, self.steps = np.radians(list(pose_deg) * 2), 1.0 / control_hz, ramp_s, 0

    def __call__(self, td):
        import torch
        obs, n = td["observation"].numpy(), len(self.GEAR)
        q, qd = obs[:, :n], obs[:, n:2 * n]  # actuator_pos, actuator_vel: the first inputs (4.1.4)
        self.steps += 1
        setpoint = min(self.steps * self.dt / self.ramp_s, 1.0) * self.target
        torque = 300.0 * (setpoint - q) - 30.0 * qd
        td["action"] = torch.as_tensor(np.clip(torque / self.GEAR, -1.0, 1.0), dtype=torch.float32)
        return td


@pytest.mark.parametrize("ankle_deg,expected", [(10.0, 3), (50.0, 2)])
def test_a_real_slow_squat_scores_e5_three_and_two_with_the_ankles_at_their_end(ankle_deg, expected):
    """Real MuJoCo, forward T0 at 1 kHz: a gradual squat (hips -50, knees -90 deg) with every joint
    far from its range ends reaches E5 3; the same squat with the ankles driven to their +50 deg end
    is "at the maximum range" (2). The top score is reachable by a fall, and it moves with the joints."""
    from safefall import api
    cases = [c for c in api.test_cases("forward") if c.name == "T0"]
    rubric = api.evaluate(_Squat([-8.0, -50.0, -90.0, ankle_deg]), "forward", cases)["cases"]["T0"]["rubric"]
    m = rubric["metrics"]
    assert rubric["E5"] == expected and m["e5_peak_speed_radps"] < 7.0 and m["e5_max_overshoot_deg"] < 2.0
    assert (m["e5_near_limit_share_by_joint"]["ankle_y_right"] > 0.5) == (expected == 2)


def test_the_locked_baseline_hold_is_not_jitter():
    """Real MuJoCo: the locked baseline's forward T0 at 1 kHz, whose legs ring after the knees land."""
    from hydra import compose, initialize_config_dir

    from conftest import ROOT
    from safefall.reporting.evaluate import evaluate_controller, evaluation_falls, make_controller
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = compose(config_name="config", overrides=["task=evaluate", "controller=locked", "baseline=null"])
    falls = evaluation_falls(cfg)[:1]
    results = evaluate_controller(cfg, make_controller(cfg), falls)
    assert results["cases"]["T0"]["rubric"]["E4"] == 3


def test_a_joint_driven_past_its_range_end_scores_e5_one():
    s = gradual_fall()
    low = RANGES[HIP_Y, 0]
    s["actuator_pos"][:, HIP_Y] = np.minimum(s["actuator_pos"][:, HIP_Y], 0.0) + _ramp(0.0, -200.0, 0.6, 1.0)
    s["actuator_pos"][:, HIP_Y] = np.maximum(s["actuator_pos"][:, HIP_Y], low - np.radians(5.0))  # 5 deg past
    m = score(s)
    assert m["E5"] == 1 and m["metrics"]["e5_max_overshoot_deg"] == pytest.approx(5.0, abs=0.01)


def test_a_joint_that_starts_at_its_range_end_and_stays_there_is_not_forcing():
    s = gradual_fall()
    for side in (0, 4):  # knees straight at the -2 deg extension end throughout, as in every standing start
        s["actuator_pos"][:, side + KNEE] = RANGES[KNEE, 1]
        s["actuator_vel"][:, side + KNEE] = 0.0
    m = score(s)
    assert m["E5"] == 3 and m["metrics"]["e5_near_limit_share"] == 0.0


HIP_X = 0


def test_standing_hip_adduction_five_degrees_from_its_end_is_not_the_maximum_range():
    """The standing pose holds the hip's adduction at 0 deg, 5 deg from its end (range -25..5):
    a pilot swaying a degree about it is not at the maximum range."""
    s = gradual_fall()
    for side in (0, 4):
        s["actuator_pos"][:, side + HIP_X] = np.radians(1.0) * np.sin(2 * np.pi * 0.5 * T)
    m = score(s)
    assert m["metrics"]["e5_near_limit_share"] == 0.0 and m["E5"] == 3


def test_hip_adduction_carried_most_of_the_way_to_its_end_is_near_it():
    s = gradual_fall()
    s["actuator_pos"][:, HIP_X] = _ramp(0.0, 4.5, 0.0, 0.5)  # 4.5 of the 5 deg to the end, held from 0.5 s
    m = score(s)
    assert m["metrics"]["e5_near_limit_share"] > 0.7 and m["E5"] == 2


def test_a_joint_that_moves_to_its_range_end_scores_e5_two():
    s = gradual_fall()
    s["actuator_pos"][:, KNEE] = _ramp(-20.0, np.degrees(RANGES[KNEE, 1]), 0.0, 0.5)  # straightens fully
    m = score(s)
    assert m["E5"] == 2 and m["metrics"]["e5_near_limit_share"] > 0.5


def test_the_near_limit_share_is_placed_on_the_joint_that_holds_its_end():
    """Known answer: the right knee straightened to its end by 0.5 s and held there, the other
    joints moving as the gradual fall's, far from their ends: the whole share is the knee's."""
    s = gradual_fall()
    s["actuator_pos"][:, KNEE] = _ramp(-20.0, np.degrees(RANGES[KNEE, 1]), 0.0, 0.5)
    m = score(s)["metrics"]
    by_joint = m["e5_near_limit_share_by_joint"]
    assert by_joint["knee_right"] == pytest.approx(m["e5_near_limit_share"]) and by_joint["knee_right"] > 0.5
    assert sum(v for k, v in by_joint.items() if k != "knee_right") == 0.0


@pytest.mark.parametrize("speed,expected", [(10.0, 2), (20.0, 1)])
def test_fast_and_very_fast_movements(speed, expected):
    s = gradual_fall()
    s["actuator_vel"][1000, KNEE] = speed
    assert score(s)["E5"] == expected


def test_e1_three_when_contact_stops_the_torso_one_when_it_keeps_falling():
    slowed = gradual_fall()
    falling = gradual_fall()
    falling["torso_velocity"][:, 2] = -2.0 * T  # accelerates through the knees' contact
    assert score(slowed)["E1"] == 3 and score(falling)["E1"] == 1


def test_e2_e3_e6_reach_one_and_three():
    s = gradual_fall()
    safe = score(s)
    low = gradual_fall()
    low["part_heights"][:, PART_NAMES.index("head")] = 0.2
    assert (safe["E2"], safe["E3"], safe["E6"]) == (3, 3, 3)
    assert (score(low, torso=True, arms_side_head_hit=True)["E2"], score(low)["E3"],
            score(low, arms_side_head_hit=True)["E6"]) == (2, 2, 2)
    hit = score(s, head_hit=True)
    assert (hit["E2"], hit["E3"], hit["E6"]) == (1, 1, 1)


def test_the_driven_speed_is_the_speed_a_motor_pushed_at_not_an_impact_jolt():
    """Known answer: a joint driven at 9 rad/s and then jolted to 20 rad/s by an impact within one
    step drove at 9; torque against the motion (braking) never counts."""
    qd = np.array([[0.0], [5.0], [9.0], [20.0], [15.0]])
    torque = np.array([[1.0], [1.0], [1.0], [1.0], [-1.0]])  # the sample's torque, set at the previous speed
    assert driven_peak_speed(qd, torque) == 9.0
    assert driven_peak_speed(qd, -torque) == 20.0  # reversed, only the last torque pushes with the motion, set at 20
    assert driven_peak_speed(qd, np.zeros_like(qd)) == 0.0
