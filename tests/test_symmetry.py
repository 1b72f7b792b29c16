"""Mirror symmetry (safefall.simulation.symmetry): a fall reflected through the pilot's sagittal
plane is a fall of the same model, and the maps say exactly how its readings change."""

from dataclasses import replace

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from safefall.learning.replay import MirrorAugmentation
from safefall.simulation.env import FallEnv, policy_observation_keys
from safefall.simulation.falls import FixedFalls, test_cases
from safefall.simulation.model import COCONTRACTED_JOINTS, default_humanoid, joint_ranges_deg, load_model
from safefall.simulation.symmetry import action_mirror, joint_mirror, mirror_fall, observation_mirror

KEYS = policy_observation_keys(observe_arms=True)


def _inputs(td) -> torch.Tensor:
    return torch.cat([td[k].reshape(1, -1) for k in KEYS], -1)


def _random_arms_fall(direction_deg: float, seed: int = 0):
    rng = np.random.default_rng(seed)
    arms = {j: float(rng.uniform(lo, hi)) for j, (lo, hi) in joint_ranges_deg(COCONTRACTED_JOINTS).items()}
    return replace(test_cases("forward")[0], direction_deg=direction_deg, arms=arms)


@pytest.mark.parametrize("direction_deg", [37.0, 160.0])
def test_a_mirrored_fall_under_mirrored_commands_reads_the_mirrored_inputs_and_the_same_reward(direction_deg):
    """200 control steps (2 s, through every impact) of random commands: the reflected fall's
    inputs are the mirror map of the original's, its reward is the same, its head-hit record too."""
    fall = _random_arms_fall(direction_deg)
    env = FallEnv(FixedFalls([fall]), 1, seed=0)
    twin = FallEnv(FixedFalls([mirror_fall(fall, env.humanoid.model)]), 1, seed=0)
    mirror_in, mirror_out = observation_mirror(env.humanoid, KEYS), action_mirror(env.humanoid)
    a, b = env.reset(), twin.reset()
    g = torch.Generator().manual_seed(1)
    worst, raw = 0.0, 0.0
    for _ in range(200):
        action = 2 * torch.rand(1, 8, generator=g) - 1
        a = env.step(a.set("action", action))["next"]
        b = twin.step(b.set("action", mirror_out(action)))["next"]
        worst = max(worst, float((mirror_in(_inputs(a)) - _inputs(b)).abs().max()))
        raw = max(raw, float((_inputs(a) - _inputs(b)).abs().max()))
        assert float(a["reward"]) == pytest.approx(float(b["reward"]), abs=1e-5)
    assert raw > 1.0  # the two falls differ ...
    assert worst < 1e-4  # ... exactly as the map says
    assert torch.equal(a["impacts", "hit"], b["impacts", "hit"]) and a["impacts", "hit"].any()


def test_mirror_maps_are_their_own_inverse():
    h = default_humanoid()
    m = observation_mirror(h, KEYS)
    x = torch.randn(5, len(m.index))
    assert torch.equal(m(m(x)), x) and not torch.equal(m(x), x)
    u = torch.randn(5, 8)
    assert torch.equal(action_mirror(h)(action_mirror(h)(u)), u)


def test_the_motors_swap_sides_with_their_signs_read_from_the_joint_axes():
    index, sign = joint_mirror(load_model(), ("hip_x_right", "knee_right", "hip_x_left", "knee_left", "abdomen_x"))
    assert index.tolist() == [2, 3, 0, 1, 4]
    assert sign.tolist() == [1, 1, 1, 1, -1]  # hip_x axes are mirrored in the MJCF; abdomen_x turns the other way


def test_a_joint_without_its_partner_is_refused():
    with pytest.raises(ValueError, match="knee_right.*no mirror partner 'knee_left'"):
        joint_mirror(load_model(), ("knee_right",))


def test_a_mirrored_fall_falls_the_other_way_with_the_arms_mirrored():
    fall = _random_arms_fall(30.0)
    twin = mirror_fall(fall, load_model())
    assert twin.direction_deg == -30.0
    assert twin.arms["shoulder1_left"] == -fall.arms["shoulder1_right"]
    assert twin.arms["elbow_left"] == fall.arms["elbow_right"] and twin.arms["abdomen_z"] == -fall.arms["abdomen_z"]


@pytest.mark.parametrize("fraction", [0.5, 1.0])
def test_augmentation_mirrors_that_share_of_a_minibatch_and_keeps_rewards(fraction):
    h = default_humanoid()
    m_in, m_out = observation_mirror(h, KEYS), action_mirror(h)
    n, width = 4000, len(m_in.index)
    batch = TensorDict({"observation": torch.randn(n, width), "action": torch.randn(n, 8),
                        "next": {"observation": torch.randn(n, width), "reward": torch.randn(n, 1)}}, [n])
    original = batch.clone()
    torch.manual_seed(0)
    out = MirrorAugmentation(m_in, m_out, fraction)(batch)
    flipped = (out["observation"] == m_in(original["observation"])).all(-1)
    assert flipped.float().mean() == pytest.approx(fraction, abs=0.03)
    assert torch.equal(out["action"][flipped], m_out(original["action"])[flipped])
    assert torch.equal(out["next", "observation"][flipped], m_in(original["next", "observation"])[flipped])
    assert torch.equal(out["observation"][~flipped], original["observation"][~flipped])
    assert torch.equal(out["next", "reward"], original["next", "reward"])


def _random_actor(observe_arms: bool = False):
    """An untrained SAC actor on the fall task's inputs: random weights, no symmetry of its own."""
    from omegaconf import OmegaConf
    from torchrl.data import Bounded

    from safefall.config import AgentConfig
    from safefall.learning.agent import make_sac_agent

    torch.manual_seed(3)
    n_in = len(observation_mirror(default_humanoid(), policy_observation_keys(observe_arms)).index)
    return make_sac_agent(Bounded(-1, 1, shape=(8,)), torch.ones(n_in),
                          OmegaConf.structured(AgentConfig(hidden_units=32)))[0]


def test_a_mirror_averaged_policy_commands_the_mirror_image_of_what_it_commands_for_the_mirrored_input():
    """a(M_o o) = M_a a(o) exactly for (pi(o) + M_a pi(M_o o)) / 2; the policy alone does not obey it."""
    from torchrl.envs import ExplorationType, set_exploration_type

    from safefall.simulation.symmetry import mirror_averaged

    h, keys = default_humanoid(), policy_observation_keys(False)
    m_in, m_out = observation_mirror(h, keys), action_mirror(h)
    actor = _random_actor()
    averaged = mirror_averaged(actor, h, keys)
    o = torch.randn(16, len(m_in.index))
    act = lambda policy, x: policy(TensorDict(observation=x, batch_size=[16])).get("action")  # noqa: E731
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        plain, plain_twin = act(actor, o), act(actor, m_in(o))
        mean, mean_twin = act(averaged, o), act(averaged, m_in(o))
    assert (m_out(plain) - plain_twin).abs().max() > 0.05
    torch.testing.assert_close(m_out(mean), mean_twin, atol=1e-6, rtol=0)
    torch.testing.assert_close(mean, 0.5 * (plain + m_out(plain_twin)), atol=1e-6, rtol=0)
    assert mean.abs().max() <= 1.0


def test_under_mirror_averaging_a_mirrored_fall_ends_as_the_mirror_image_of_the_fall():
    """The mirrored fall hits the same parts at the same speeds under the averaged policy; under the
    plain (random) policy the two falls end differently."""
    from safefall.api import env_config
    from safefall.reporting.evaluate import policy_controller, run_falls

    fall = _random_arms_fall(25.0)
    falls = [fall, mirror_fall(fall, load_model())]
    env_cfg = env_config()
    actor = _random_actor()

    def outcome(mirror_average: bool):
        results, _ = run_falls(env_cfg, policy_controller(actor, env_cfg=env_cfg, mirror_average=mirror_average),
                               falls, control_hz=100.0, substeps=10, seed=0)
        a, b = (results[f.name]["bodies"] for f in falls)
        speed = lambda part: part["impact_velocity_mps"] or 0.0  # noqa: E731 (None: no impact)
        return max(abs(speed(a[p]) - speed(b[p])) for p in a), a, b

    gap_plain, _, _ = outcome(False)
    gap_mean, a, b = outcome(True)
    assert gap_plain > 0.05
    assert gap_mean < 1e-3
    assert {p for p in a if a[p]["hit"]} == {p for p in b if b[p]["hit"]}


def test_a_mirrored_policy_drives_a_fall_as_the_policy_drives_its_mirror_image():
    """Mirrored: a(o) = M_a pi(M_o o), so the mirror image of a 100-deg (left) fall under it lands as
    the fall itself under the policy, part by part (the route's ``mirror:`` target: a left-trained
    controller on right falls); the plain policy on the mirrored fall lands differently."""
    from torchrl.envs import ExplorationType, set_exploration_type

    from safefall.api import env_config
    from safefall.reporting.evaluate import policy_controller, run_falls
    from safefall.simulation.symmetry import mirrored

    h, keys = default_humanoid(), policy_observation_keys(False)
    actor = _random_actor()
    o = torch.randn(4, len(observation_mirror(h, keys).index))
    act = lambda policy, x: policy(TensorDict(observation=x, batch_size=[4])).get("action")  # noqa: E731
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        torch.testing.assert_close(act(mirrored(actor, h, keys), o), action_mirror(h)(act(actor, observation_mirror(h, keys)(o))))

    fall = _random_arms_fall(100.0)
    twin = replace(mirror_fall(fall, load_model()), name="twin")
    env_cfg = env_config()

    def impacts(falls, mirror: bool):
        controller = policy_controller(actor, env_cfg=env_cfg, mirrored=mirror)
        assert controller.record().get("mirrored", False) == mirror
        results, _ = run_falls(env_cfg, controller, falls, control_hz=100.0, substeps=10, seed=0)
        return results[falls[0].name]["categories"]

    own, mirror_of, plain_on_twin = impacts([fall], False), impacts([twin], True), impacts([twin], False)
    speed = lambda c: c["impact_velocity_mps"] or 0.0  # noqa: E731 (None: no impact)
    assert max(abs(speed(own[k]) - speed(mirror_of[k])) for k in own) < 1e-3
    assert {k for k in own if own[k]["hit"]} == {k for k in mirror_of if mirror_of[k]["hit"]}
    assert max(abs(speed(own[k]) - speed(plain_on_twin[k])) for k in own) > 0.05
