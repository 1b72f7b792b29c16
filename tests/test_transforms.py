"""The thesis's layers as TorchRL transforms, each on its own."""

import math

import numpy as np
import pytest
import torch
from torchrl.envs import TransformedEnv
from torchrl.envs.utils import check_env_specs, step_mdp

from safefall.simulation.env import ACTUATED_JOINTS, POLICY_OBSERVATION_KEYS, FallEnv
from safefall.simulation.falls import FallSampler
from safefall.simulation.actuation import MotorConfig, SetpointConfig
from safefall.simulation.transforms import ActionLowPass, InputNoise, ObservationAssembly


def _env(transform, n=1, control_hz=100.0, substeps=2, seed=0):
    # the motors' speed envelope off, so the torque reads the filtered command exactly
    return TransformedEnv(FallEnv(FallSampler("forward"), n, control_hz=control_hz, substeps=substeps, seed=seed,
                                  motor=MotorConfig(envelope=False)), transform)


def _step_response(env, steps):
    td = env.reset()
    out = []
    for _ in range(steps):
        td = env.step(td.set("action", torch.ones(env.batch_size + (8,))))
        out.append(td["next", "action_filter_state"][0, 0].item())
        td = step_mdp(td)
    return np.array(out)


def test_lowpass_cutoff_from_its_step_response():
    # at 1 kHz a 30 Hz first-order lag reaches 1 - 1/e after one time constant, 1 / (2 pi 30) s
    y = _step_response(_env(ActionLowPass(30.0, 1000.0), control_hz=1000.0, substeps=1), 40)
    k = np.flatnonzero(y >= 1 - math.exp(-1))[0]
    # linear interpolation between the two samples around 63.2 %, sample k is at t = (k + 1) ms
    t_prev, t_k = k * 1e-3, (k + 1) * 1e-3
    y_prev = y[k - 1] if k > 0 else 0.0
    tau = t_prev + (1 - math.exp(-1) - y_prev) / (y[k] - y_prev) * (t_k - t_prev)
    assert 1 / (2 * math.pi * tau) == pytest.approx(30.0, rel=0.05)


def test_lowpass_cutoff_is_the_same_at_100_hz():
    alpha = ActionLowPass(30.0, 100.0).alpha
    y = _step_response(_env(ActionLowPass(30.0, 100.0)), 3)
    np.testing.assert_allclose(y, 1 - (1 - alpha) ** np.arange(1, 4), rtol=1e-6)
    assert -0.01 / math.log(1 - alpha) == pytest.approx(1 / (2 * math.pi * 30.0))


def test_lowpass_state_resets_with_the_episode():
    env = _env(ActionLowPass(30.0, 100.0), n=2)
    td = env.reset()
    td = step_mdp(env.step(td.set("action", torch.ones(2, 8))))
    assert (td["action_filter_state"] > 0).all()
    td = env.reset(td.set("_reset", torch.tensor([[True], [False]])))
    assert (td["action_filter_state"][0] == 0).all() and (td["action_filter_state"][1] > 0).all()


@pytest.mark.parametrize("relative", [False, True], ids=["absolute", "relative"])
def test_under_set_points_the_filter_starts_each_fall_at_the_initial_pose(relative):
    """A filter started at zero would mean mid-range targets, and the servo would pull the joints
    away from the initial pose while the filter settles (knees 15.6 deg in 100 ms at 4.8 Hz,
    docs/experiments.md). Started at the initial pose's targets, a policy that asks to hold the
    pose moves the knees in the first 100 ms of two backward falls no more than with no filter
    (about 5 deg: they start at their extension end, 5 deg outside the target range); a partial
    reset restarts only its own fall."""
    def knee_pull_deg(cutoff_hz: float) -> float:
        env = TransformedEnv(FallEnv(FallSampler("backward"), 2, seed=0, setpoint=SetpointConfig(enabled=True, relative=relative)),
                             ActionLowPass(cutoff_hz, 100.0))
        base, td = env.base_env, env.reset()
        q0 = np.stack([d.qpos[base.humanoid.actuated_qpos] for d in base.datas])
        hold = torch.as_tensor(base.servo.actions(q0), dtype=torch.float32)
        torch.testing.assert_close(td["action_filter_state"], hold)
        knees = [j for j, name in enumerate(ACTUATED_JOINTS) if name.startswith("knee")]
        pull = 0.0
        for _ in range(10):
            td = step_mdp(env.step(td.set("action", hold)))
            q = np.stack([d.qpos[base.humanoid.actuated_qpos] for d in base.datas])
            pull = max(pull, float(np.degrees(np.abs(q - q0)[:, knees]).max()))
        td = step_mdp(env.step(td.set("action", torch.full((2, 8), 0.5))))  # moves both filters off the hold
        kept = td["action_filter_state"][1].clone()
        td = env.reset(td.set("_reset", torch.tensor([[True], [False]])))
        q0_new = base.datas[0].qpos[base.humanoid.actuated_qpos]
        torch.testing.assert_close(td["action_filter_state"][0], torch.as_tensor(base.servo.actions(q0_new, 0),
                                                                                 dtype=torch.float32))
        assert torch.equal(td["action_filter_state"][1], kept) and not torch.equal(kept, hold[1])
        return pull
    unfiltered = knee_pull_deg(1e6)
    assert knee_pull_deg(4.8) <= unfiltered + 0.5  # measured equal; 15.6 deg when the filter started at zero
    assert unfiltered < 10.0


def test_lowpass_keeps_the_agents_action_and_sends_the_filtered_one():
    env = _env(ActionLowPass(30.0, 100.0))
    td = env.reset()
    td = env.step(td.set("action", torch.ones(1, 8)))
    assert (td["action"] == 1).all()
    alpha = env.transform.alpha
    torch.testing.assert_close(td["next", "actuator_torque"][0], torch.as_tensor(alpha * env.base_env.humanoid.gear,
                                                                                  dtype=torch.float32))


def test_observation_assembly_concatenates_the_thesis_inputs_in_order():
    env = _env(ObservationAssembly())
    td = env.reset()
    assert td["observation"].shape == (1, 97)
    torch.testing.assert_close(td["observation"], torch.cat([td[k] for k in POLICY_OBSERVATION_KEYS], -1))
    assert env.observation_spec["observation"].shape == (1, 97)


def test_the_30_hz_filter_sits_inside_make_environment_at_1_khz(make_cfg):
    """The env training and evaluation build (make_environment) filters the motor signal at
    env.lowpass_cutoff_hz whatever the control rate: a step command at 1 kHz reaches the motors as
    1 - (1 - a)^k with a = 1 - exp(-2 pi 30 / 1000)."""
    from safefall.learning.factory import make_environment
    from safefall.simulation.falls import FixedFalls, test_cases
    env = make_environment(make_cfg("env.motor.envelope=false").env, FixedFalls(test_cases("forward")[:1]),
                           control_hz=1000.0, substeps=1)
    lowpass = [t for t in env.transform if isinstance(t, ActionLowPass)]
    assert len(lowpass) == 1 and lowpass[0].cutoff_hz == 30.0
    td = env.reset()
    torque = []
    for _ in range(5):
        td = env.step(td.set("action", torch.ones(1, 8)))
        torque.append(td["next", "actuator_torque"][0].numpy() / env.base_env.humanoid.gear)
        td = step_mdp(td)
    a = 1 - math.exp(-2 * math.pi * 30.0 / 1000.0)
    np.testing.assert_allclose(np.array(torque)[:, 0], 1 - (1 - a) ** np.arange(1, 6), rtol=1e-5)


def test_input_noise_has_two_percent_of_max_abs_std():
    from torchrl.envs import Compose
    scale = torch.linspace(1.0, 50.0, 97)
    env = TransformedEnv(FallEnv(FallSampler("forward"), 64, seed=0), Compose(ObservationAssembly(),
                                                                               InputNoise(scale, 0.02)))
    clean = TransformedEnv(FallEnv(FallSampler("forward"), 64, seed=0), ObservationAssembly())
    env.set_seed(0)
    clean.set_seed(0)
    noise = env.reset()["observation"] - clean.reset()["observation"]
    std = noise.std(0)
    ratio = std / (0.02 * scale)
    assert ratio.mean().item() == pytest.approx(1.0, abs=0.1)
    check_env_specs(env, seed=0)
