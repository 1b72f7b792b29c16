"""The sign and shape of each reward term (Eq. 4.4-4.7), alone and in the env."""

import numpy as np
import pytest
import torch
from torchrl.envs.utils import step_mdp

from safefall.simulation import reward as R
from safefall.simulation.actuation import MotorConfig
from safefall.simulation.env import FallEnv
from safefall.simulation.falls import FixedFalls, test_cases
from safefall.simulation.model import IMPACT_CATEGORIES, PART_NAMES

W = R.RewardWeights()


def test_body_impact_is_negative_for_any_contact_force():
    assert R.body_impact(np.array([0.0]), W)[0] == 0.0
    assert R.body_impact(np.array([1000.0]), W)[0] == pytest.approx(-3e-3)


def test_vertical_energy_penalises_falling_and_rewards_rising():
    down = R.vertical_energy(np.array([0.9]), np.array([1.0]), 0.01, W)[0]
    up = R.vertical_energy(np.array([1.0]), np.array([0.9]), 0.01, W)[0]
    assert down == pytest.approx(-2.0 * 0.01 / 0.01) and up == -down


def test_head_risk_only_below_threshold_and_only_moving_down():
    dt = 0.01
    assert R.head_risk(np.array([0.5]), np.array([0.6]), dt, W)[0] == 0.0  # above c_h
    assert R.head_risk(np.array([0.2]), np.array([0.1]), dt, W)[0] == 0.0  # below, rising
    low = R.head_risk(np.array([0.2]), np.array([0.25]), dt, W)[0]  # below, falling at 5 m/s
    assert low == pytest.approx(-0.2 * 0.1 * 5.0)


def test_actuation_cost_is_quadratic_and_negative():
    assert R.actuation_cost(np.zeros((1, 8)), W)[0] == 0.0
    assert R.actuation_cost(np.full((1, 8), 0.5), W)[0] == pytest.approx(-5e-3 * 8 * 0.25)


def test_terms_split_into_future_and_immediate_parts():
    assert R.FUTURE_TERMS == ("impact", "energy", "head", "head_contact", "torso_contact")
    assert R.IMMEDIATE_TERMS == ("actuation", "upright", "range_end", "joint_speed", "action_rate",
                                "trunk_rotation")


def test_torso_tilt_cost_is_zero_upright_and_c_u_lying_flat():
    w = R.RewardWeights(upright=0.05)
    cost = R.torso_tilt_cost(np.array([1.0, 0.0, -1.0]), w)
    np.testing.assert_allclose(cost, [0.0, -0.05, -0.1])
    assert R.torso_tilt_cost(np.array([0.0]), W)[0] == 0.0  # off by default (not in the thesis)


def test_torso_tilt_cost_grows_as_a_forward_fall_tips_the_torso():
    """Freed forward fall with the term on: the cost is 0 at the start and mounts as the torso
    tips toward the floor, and it is part of the immediate (not rewritten) reward."""
    env = FallEnv(FixedFalls(test_cases("forward")[:1]), 1, reward_weights=R.RewardWeights(upright=0.05))
    td = env.reset()
    costs, immediate, actuation = [], [], []
    for _ in range(env.max_steps):
        td = env.step(td.set("action", torch.zeros(1, 8)))
        costs.append(td["next", "reward_terms", "upright"].item())
        immediate.append(td["next", "reward_immediate"].item())
        actuation.append(td["next", "reward_terms", "actuation"].item())
        td = step_mdp(td)
    assert -0.01 < costs[0] <= 0.0 and min(costs) < -0.04  # near 0 standing, near -c_u lying down
    np.testing.assert_allclose(immediate, np.add(costs, actuation), atol=1e-6)


def test_each_term_has_its_sign_over_a_real_fall():
    """A freed forward fall with a constant action: impact, energy and head terms add up negative,
    the actuation cost too, and reward = future + immediate at every step."""
    env = FallEnv(FixedFalls(test_cases("forward")[:1]), 1)
    td = env.reset()
    steps = []
    for _ in range(env.max_steps):
        td = env.step(td.set("action", torch.full((1, 8), 0.1)))
        steps.append(td["next"].clone())
        td = step_mdp(td)
    r = torch.stack(steps, 0)
    terms = r["reward_terms"]
    assert terms["impact"].sum() < 0 and (terms["impact"] <= 0).all()
    assert terms["energy"].sum() < 0
    assert terms["head"].sum() < 0 and (terms["head"] <= 0).all()
    assert (terms["actuation"] < 0).all()
    torch.testing.assert_close(r["reward_future"], terms["impact"] + terms["energy"] + terms["head"])
    for t in ("upright", "range_end", "joint_speed", "action_rate", "trunk_rotation"):
        assert (terms[t] == 0).all(), t  # off by default
    torch.testing.assert_close(r["reward_immediate"], sum(terms[t] for t in R.IMMEDIATE_TERMS))
    torch.testing.assert_close(r["reward"], r["reward_future"] + r["reward_immediate"])


def test_head_contact_costs_c_hc_once_on_the_step_the_head_first_touches_the_floor():
    """Freed forward T0 hits the head (section 5.1's freed baseline): with the term on, exactly one
    step carries -c_hc, the one whose running record first shows the head hit, and it is part of
    the future (rewritten) reward. Off by default (not in the thesis)."""
    env = FallEnv(FixedFalls(test_cases("forward")[:1]), 1, reward_weights=R.RewardWeights(head_contact=2.0))
    td = env.reset()
    costs, future_minus_rest, hits = [], [], []
    for _ in range(env.max_steps):
        td = env.step(td.set("action", torch.zeros(1, 8)))
        nxt = td["next"]
        costs.append(nxt["reward_terms", "head_contact"].item())
        future_minus_rest.append(nxt["reward_future"].item() - sum(nxt["reward_terms", t].item() for t in ("impact", "energy", "head")))
        hits.append(bool(nxt["impacts", "hit"][0, 0]))
        td = td["next"]
    first = hits.index(True)
    assert costs[first] == -2.0 and sum(costs) == -2.0
    np.testing.assert_allclose(future_minus_rest, costs, atol=1e-5)
    assert R.head_contact_cost(np.array([True]), W)[0] == 0.0


def test_head_contact_costs_nothing_in_a_fall_that_keeps_the_head_off_the_floor():
    env = FallEnv(FixedFalls(test_cases("forward")[:1]), 1, episode_s=0.2, reward_weights=R.RewardWeights(head_contact=2.0))
    td = env.reset()
    for _ in range(env.max_steps):
        td = env.step(td.set("action", torch.zeros(1, 8)))
        assert td["next", "reward_terms", "head_contact"].item() == 0.0
        td = td["next"]


def _torso_contact_costs(direction: str, **env_kw) -> tuple[list[float], list[bool], list[float]]:
    """Per step of test case T0 with the torso-contact cost on (c_tc = 2): the cost, whether the
    running record shows a torso/waist hit, and the future reward less the other future terms."""
    env = FallEnv(FixedFalls(test_cases(direction)[:1]), 1, reward_weights=R.RewardWeights(torso_contact=2.0), **env_kw)
    parts = [PART_NAMES.index(p) for p in IMPACT_CATEGORIES["torso_waist"]]
    td = env.reset()
    costs, hits, rest = [], [], []
    for _ in range(env.max_steps):
        nxt = env.step(td.set("action", torch.zeros(1, 8)))["next"]
        costs.append(nxt["reward_terms", "torso_contact"].item())
        hits.append(bool(nxt["impacts", "hit"][0, parts].any()))
        rest.append(nxt["reward_future"].item() - sum(nxt["reward_terms", t].item() for t in R.FUTURE_TERMS if t != "torso_contact"))
        td = nxt
    return costs, hits, rest


def test_torso_contact_costs_c_tc_once_on_the_step_the_torso_or_waist_first_touches_the_floor():
    """Locked backward T0 lands the torso/waist (the shipped baseline: 8 of 9 backward cases): one
    step carries -c_tc, the first whose running record shows a torso/waist hit, and it is part of
    the future (rewritten) reward. Off by default (not in the thesis)."""
    costs, hits, rest = _torso_contact_costs("backward", actuation="locked")
    first = hits.index(True)
    assert costs[first] == -2.0 and sum(costs) == -2.0
    np.testing.assert_allclose(rest, costs, atol=1e-5)
    assert R.torso_contact_cost(np.array([True]), W)[0] == 0.0


def test_torso_contact_costs_nothing_where_the_torso_and_waist_stay_off_the_floor():
    """Locked forward T0 lands no torso/waist (0 of 9 forward cases): the cost stays 0."""
    costs, hits, _ = _torso_contact_costs("forward", actuation="locked")
    assert not any(hits) and all(c == 0.0 for c in costs)


def test_a_joint_counts_at_a_range_end_it_moved_into_not_one_it_started_at():
    """Known answer on one joint with range [-1, 1] rad: starting at -1 it is not counted there;
    once it has left and come back it is; arriving at +1 it is counted at once."""
    w = R.RewardWeights(range_end=0.01)
    ranges = np.array([[-1.0, 1.0]])
    left = ~R.range_ends_reached(np.array([[-1.0]]), ranges, w)  # the starting state, as the env keeps it
    counted = []
    for q in (-1.0, -0.5, -0.999, 0.0, 0.999):
        at = R.range_ends_reached(np.array([[q]]), ranges, w)
        left |= ~at
        counted.append(R.range_end_cost(at, left, w)[0] < 0)
    assert counted == [False, False, True, False, True]
    three = np.array([[[True, False], [False, False], [False, True]]])  # two of three joints at an end
    np.testing.assert_allclose(R.range_end_cost(three, np.ones_like(three), w), [-0.02])


def test_range_end_cost_charges_joints_a_full_command_drives_into_their_end_stops():
    """A fall under a constant full command on every motor, the term on: nothing is charged on the
    first step (no joint has had time to reach an end; the knee that starts at its extension end is
    not counted), joints pressed at their ends are charged c_re each by the end, and the term is part
    of the immediate (not rewritten) reward."""
    c = 0.01
    env = FallEnv(FixedFalls(test_cases("forward")[:1]), 1, reward_weights=R.RewardWeights(range_end=c))
    td = env.reset()
    costs, immediate, rest = [], [], []
    for _ in range(env.max_steps):
        td = env.step(td.set("action", torch.ones(1, 8)))
        nxt = td["next"]
        costs.append(nxt["reward_terms", "range_end"].item())
        immediate.append(nxt["reward_immediate"].item())
        rest.append(sum(nxt["reward_terms", t].item() for t in R.IMMEDIATE_TERMS if t != "range_end"))
        td = step_mdp(td)
    counts = -np.array(costs) / c
    assert costs[0] == 0.0
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-4)  # whole joints
    assert 1 <= counts[-1] <= 8
    np.testing.assert_allclose(immediate, np.add(costs, rest), atol=1e-6)


def test_joint_speed_cost_is_c_js_times_the_squared_joint_speeds():
    """Known answer, and a real fall: one joint at 10 rad/s costs c_js x 100; a freed fall (zero
    command) is charged from the speeds its joints reach, as the env's observed speeds say."""
    w = R.RewardWeights(joint_speed=1e-4)
    np.testing.assert_allclose(R.joint_speed_cost(np.array([[10.0] + [0.0] * 7]), w), [-0.01])
    env = FallEnv(FixedFalls(test_cases("backward")[:1]), 1, reward_weights=w)
    td = env.reset()
    for _ in range(env.max_steps // 2):
        td = env.step(td.set("action", torch.zeros(1, 8)))
        nxt = td["next"]
        expected = -1e-4 * float((nxt["actuator_vel"].double() ** 2).sum())
        assert nxt["reward_terms", "joint_speed"].item() == pytest.approx(expected, rel=1e-4, abs=1e-9)
        td = step_mdp(td)
    assert nxt["reward_terms", "joint_speed"].item() < 0  # the joints move in a freed fall


def test_action_rate_cost_charges_each_change_of_the_motor_command():
    """Known answer, and a real fall: a command held constant costs nothing after its first step
    (which is compared with zero, the filter's reset state), a command that flips sign costs
    c_ar x 8 x 2^2 on each step, and a new fall starts from zero again."""
    w = R.RewardWeights(action_rate=0.05)
    np.testing.assert_allclose(R.action_rate_cost(np.array([[1.0] + [0.0] * 7]), np.zeros((1, 8)), w), [-0.05])
    env = FallEnv(FixedFalls(test_cases("backward")[:1]), 1, reward_weights=w)
    td = env.reset()
    costs = []
    for sign in (0.5, 0.5, 0.5, 1.0, -1.0, 1.0):
        td = env.step(td.set("action", torch.full((1, 8), sign)))
        costs.append(td["next", "reward_terms", "action_rate"].item())
        td = step_mdp(td)
    np.testing.assert_allclose(costs, [-0.05 * 8 * 0.25, 0.0, 0.0, -0.05 * 8 * 0.25, -0.05 * 8 * 4, -0.05 * 8 * 4], rtol=1e-6)
    td = env.reset()
    td = env.step(td.set("action", torch.full((1, 8), 0.5)))
    assert td["next", "reward_terms", "action_rate"].item() == pytest.approx(-0.05 * 8 * 0.25)


def test_trunk_rotation_cost_charges_the_torso_spin_only_once_a_knee_is_down():
    """Known answer, and a freed forward T0: no step is charged before the knees land; from the
    knee impact on, each step costs -c_tr |omega|^2 of the torso IMU's gyro reading. A backward
    fall never lands on the knees and is never charged. Off by default (not in the thesis)."""
    w = R.RewardWeights(trunk_rotation=0.01)
    gyro = np.array([[3.0, 0.0, 4.0], [3.0, 0.0, 4.0]])
    np.testing.assert_allclose(R.trunk_rotation_cost(gyro, np.array([False, True]), w), [0.0, -0.25])
    for direction, lands in (("forward", True), ("backward", False)):
        env = FallEnv(FixedFalls(test_cases(direction)[:1]), 1, reward_weights=w)
        td = env.reset()
        charged = []
        for _ in range(env.max_steps):
            td = env.step(td.set("action", torch.zeros(1, 8)))
            nxt = td["next"]
            knee = bool(nxt["impacts", "hit"][0, PART_NAMES.index("knee")])
            torso = nxt["imu_gyro"][0, 3:6].double()
            expected = -0.01 * float((torso ** 2).sum()) if knee else 0.0
            assert nxt["reward_terms", "trunk_rotation"].item() == pytest.approx(expected, rel=1e-4, abs=1e-9)
            charged.append(knee)
            td = step_mdp(td)
        assert any(charged) == lands and not charged[0], direction


def test_joint_speed_cost_above_a_speed_charges_only_each_joints_peak_excess():
    """Known answer: with v_js = 7 rad/s a joint at 10 rad/s costs c_js x 3^2, one at 6 nothing. In a
    freed fall the env charges each joint's peak over the control step's physics steps, so the cost
    is at least the excess of the speeds observed at the step's end, and it charges something."""
    w = R.RewardWeights(joint_speed=0.01, joint_speed_above_radps=7.0)
    np.testing.assert_allclose(R.joint_speed_cost(np.array([[10.0, -6.0] + [0.0] * 6]), w), [-0.09])
    w = R.RewardWeights(joint_speed=0.01, joint_speed_above_radps=2.0)
    env = FallEnv(FixedFalls(test_cases("backward")[:1]), 1, reward_weights=w)
    td = env.reset()
    costs = []
    for _ in range(env.max_steps // 2):
        td = env.step(td.set("action", torch.zeros(1, 8)))
        nxt = td["next"]
        at_end = float(R.joint_speed_cost(nxt["actuator_vel"].double().numpy(), w)[0])
        costs.append(nxt["reward_terms", "joint_speed"].item())
        assert costs[-1] <= at_end + 1e-6
        td = step_mdp(td)
    assert min(costs) < 0 and max(costs) == 0.0  # charged while a joint passes 2 rad/s, not before


def test_joint_speed_cost_with_firmware_charges_only_while_the_limits_are_on():
    """``joint_speed_with_firmware``: a run switched to the firmware limits partway
    (``train.firmware_from_steps``) pays the joint-speed cost only after the switch. Bare motors,
    the term reads 0 in a fall where joints pass the speed; switched on, the same fall is charged."""
    w = R.RewardWeights(joint_speed=0.01, joint_speed_above_radps=2.0, joint_speed_with_firmware=True)
    env = FallEnv(FixedFalls(test_cases("backward")[:1]), 1, reward_weights=w,
                  motor=MotorConfig(speed_limit_radps=6.0, speed_limit_band_radps=2.0))

    def costs(firmware: bool) -> list[float]:
        env.set_firmware(firmware)
        td, out = env.reset(), []
        for _ in range(env.max_steps // 2):
            td = env.step(td.set("action", torch.zeros(1, 8)))
            out.append(td["next", "reward_terms", "joint_speed"].item())
            td = step_mdp(td)
        return out

    assert max(map(abs, costs(False))) == 0.0
    assert min(costs(True)) < 0
