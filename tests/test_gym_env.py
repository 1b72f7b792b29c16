"""gymnasium.make("safefall/ExoFall-v0"): the fall task for other RL libraries."""

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import safefall  # noqa: F401  (registers the env)
from conftest import ROOT, lowpass_cutoff_hz
from safefall.simulation.model import PART_NAMES


@pytest.fixture(scope="module")
def env():
    env = gymnasium.make("safefall/ExoFall-v0", direction="forward")
    yield env
    env.close()


@pytest.mark.filterwarnings("ignore:.*infinity")  # an unbounded Box is what the 97 inputs are
def test_it_passes_gymnasiums_env_checker(env):
    check_env(env.unwrapped, skip_render_check=True)


def test_random_actions_run_one_fall_to_its_truncation(env):
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs) and info["fall"]["name"] == "forward_train"
    steps, total = 0, 0.0
    while True:
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        steps, total = steps + 1, total + reward
        assert reward == pytest.approx(info["reward_future"] + info["reward_immediate"], abs=1e-5)
        if terminated or truncated:
            break
    assert steps == 200 and truncated  # 2 s at 100 Hz
    assert set(info["impacts"]) == set(PART_NAMES)
    assert any(part["hit"] for part in info["impacts"].values())  # a fall ends on the floor
    assert np.isfinite(total)


def test_a_seed_reproduces_the_fall(env):
    a, _ = env.reset(seed=7)
    b, _ = env.reset(seed=7)
    c, _ = env.reset(seed=8)
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_a_test_case_can_be_chosen_by_name(env):
    _, info = env.reset(options={"fall": "T_AB"})
    assert info["fall"]["name"] == "T_AB"
    with pytest.raises(ValueError, match="T0"):
        env.reset(options={"fall": "T9"})


def test_the_locked_baseline_hits_the_head_at_T0_where_a_policy_may_not():
    """The reward and impacts in info are the task's: a fall with no action hits the head (the
    freed joints, 4.2) and the head term of the reward says so."""
    env = gymnasium.make("safefall/ExoFall-v0", direction="forward")
    env.reset(options={"fall": "T0"})
    head_terms = []
    while True:
        _, _, terminated, truncated, info = env.step(np.zeros(8, dtype=np.float32))
        head_terms.append(info["reward_terms"]["head"])
        if terminated or truncated:
            break
    assert info["head_hit"] and min(head_terms) < 0


def test_a_shipped_controller_runs_in_the_gym_env_it_was_trained_in():
    """env=policy.env_config gives the Gym env the controller's configuration (the shipped backward
    one filters at 4.8 Hz, the default 30 Hz), and its mean action on the Gym env's numpy inputs
    keeps the head off the floor in T0, as its nine test cases at 1 kHz say."""
    import torch
    from tensordict import TensorDict

    policy = safefall.load_controller(ROOT / "controllers" / "backward")
    env = gymnasium.make("safefall/ExoFall-v0", direction="backward", env=policy.env_config)
    default = gymnasium.make("safefall/ExoFall-v0", direction="backward")

    assert lowpass_cutoff_hz(env.unwrapped._env) == 4.8 and lowpass_cutoff_hz(default.unwrapped._env) == 30.0
    obs, _ = env.reset(options={"fall": "T0"})
    while True:
        with torch.no_grad():
            action = policy(TensorDict({"observation": torch.as_tensor(obs)[None]}, [1]))["action"][0].numpy()
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    assert not info["head_hit"]
    env.close()
    default.close()
