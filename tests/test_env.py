"""FallEnv: batched TorchRL env over MuJoCo (section 4.1)."""

import numpy as np
import pytest
import torch
from torchrl.envs import Compose, TransformedEnv
from torchrl.envs.utils import check_env_specs, step_mdp

from safefall.simulation.env import FallEnv
from safefall.simulation.falls import FallSampler, FixedFalls, test_cases
from safefall.simulation.model import COCONTRACTED_JOINTS
from safefall.simulation.transforms import ActionLowPass, ObservationAssembly


@pytest.mark.parametrize("n", [1, 3])
def test_bare_env_passes_torchrl_spec_check(n):
    check_env_specs(FallEnv(FallSampler("forward"), n, seed=0), seed=0)


@pytest.mark.parametrize("n", [1, 3])
def test_transformed_env_passes_torchrl_spec_check(n):
    env = TransformedEnv(FallEnv(FallSampler("backward"), n, seed=0),
                         Compose(ActionLowPass(30, 100), ObservationAssembly()))
    check_env_specs(env, seed=0)


@pytest.mark.parametrize("n", [0, -2, 1.5])
def test_non_positive_batch_size_is_rejected(n):
    with pytest.raises(ValueError, match="num_envs .* must be a positive integer"):
        FallEnv(FallSampler("forward"), n)


def test_unknown_actuation_names_the_choices():
    with pytest.raises(ValueError, match=r"unknown actuation 'stiff'.*\['motors', 'locked'\]"):
        FallEnv(FallSampler("forward"), 1, actuation="stiff")


def test_timestep_follows_the_control_rate():
    train = FallEnv(FallSampler("forward"), 1, control_hz=100, substeps=2)
    test = FallEnv(FallSampler("forward"), 1, control_hz=1000, substeps=1)
    assert train.models[0].opt.timestep == pytest.approx(0.005) and train.max_steps == 200
    assert test.models[0].opt.timestep == pytest.approx(0.001) and test.max_steps == 2000


def test_episode_is_truncated_after_two_seconds_never_terminated():
    env = FallEnv(FallSampler("forward"), 2, seed=0)
    rollout = env.rollout(250, break_when_any_done=True)
    assert rollout.shape == (2, 200)
    assert rollout["next", "truncated"][:, -1].all() and not rollout["next", "truncated"][:, :-1].any()
    assert not rollout["next", "terminated"].any()
    assert rollout["next", "time"][0, -1].item() == pytest.approx(2.0)


def test_same_seed_gives_the_same_falls_and_trajectory():
    def run(seed):
        env = FallEnv(FallSampler("forward"), 2, seed=seed)
        torch.manual_seed(0)
        return env.rollout(20)
    a, b, c = run(3), run(3), run(4)
    torch.testing.assert_close(a["next", "imu_accel"], b["next", "imu_accel"])
    assert not torch.allclose(a["actuator_pos"][:, 0], c["actuator_pos"][:, 0])


def test_partial_reset_leaves_other_falls_running():
    env = FallEnv(FallSampler("forward"), 2, seed=0)
    td = env.reset()
    for _ in range(10):
        td = step_mdp(env.rand_step(td))
    t_before = td["time"].clone()
    td = env.reset(td.set("_reset", torch.tensor([[True], [False]])))
    assert td["time"][0].item() == 0.0
    assert td["time"][1].item() == pytest.approx(t_before[1].item())


def test_initial_state_follows_the_fall_spec():
    (t0,) = test_cases("forward")[:1]
    env = FallEnv(FixedFalls([t0]), 1)
    env.reset()
    m, d, h = env.models[0], env.datas[0], env.humanoid
    assert d.qpos[2] == pytest.approx(0.87 * np.cos(np.radians(0.75 * 10)))
    up = d.xmat[m.body("pelvis").id].reshape(3, 3)[:, 2]
    assert np.degrees(np.arccos(up[2])) == pytest.approx(10.0) and up[0] > 0 and abs(up[1]) < 1e-9
    np.testing.assert_allclose(d.qvel[:3], [0.4, 0.0, 0.0])
    np.testing.assert_allclose(d.qvel[3:6], [0.0, 0.8, 0.0])
    assert mujoco_total_mass(env) == pytest.approx(80.0)
    # co-contracted joints: spring reference = initial pose
    np.testing.assert_allclose(m.qpos_spring[h.cocontracted_qpos], d.qpos[h.cocontracted_qpos])
    assert np.degrees(d.qpos[h.qpos_address("abdomen_y")]) == pytest.approx(22.5)


def mujoco_total_mass(env):
    return env.total_mass()[0]


def test_locked_baseline_holds_the_initial_pose_with_75_nm_per_rad():
    (t0,) = test_cases("forward")[:1]
    env = FallEnv(FixedFalls([t0]), 1, actuation="locked")
    td = env.reset()
    m, h = env.models[0], env.humanoid
    np.testing.assert_allclose(m.jnt_stiffness[h.actuated_jnt], 75.0)
    np.testing.assert_allclose(m.dof_damping[h.actuated_dof], 2.5)
    np.testing.assert_allclose(m.qpos_spring[h.actuated_qpos], env.datas[0].qpos[h.actuated_qpos])
    td = env.step(td.set("action", torch.ones(1, 8)))  # actions are ignored
    assert (env.datas[0].ctrl == 0).all()
    assert td["next", "reward_terms", "actuation"].item() == 0.0


def test_motors_apply_gear_times_action():
    env = FallEnv(FallSampler("forward"), 1, seed=0)
    td = env.reset()
    td = env.step(td.set("action", torch.full((1, 8), 0.5)))
    np.testing.assert_allclose(td["next", "actuator_torque"][0].numpy(), 0.5 * env.humanoid.gear, rtol=1e-6)


def test_observations_have_the_thesis_inputs():
    env = FallEnv(FallSampler("forward"), 1, seed=0)
    td = env.reset()
    assert td["actuator_pos"].shape == td["actuator_vel"].shape == td["actuator_torque"].shape == (1, 8)
    assert td["imu_accel"].shape == td["imu_gyro"].shape == td["imu_velocity"].shape == td["imu_gravity"].shape == (1, 18)
    # gravity sensor: |g| = 9.81 per IMU
    g = td["imu_gravity"].reshape(6, 3).norm(dim=-1)
    torch.testing.assert_close(g, torch.full((6,), 9.81))


def test_arm_pose_is_an_opt_in_input_appended_after_the_thesis_inputs(make_cfg):
    """env.observe_arms: the 9 upper-body angles (rad) of the fall's arms, after the 97 inputs."""
    from safefall.learning.factory import make_environment
    fall = test_cases("forward")[8]  # T_AB: arms back
    plain = make_environment(make_cfg().env, FixedFalls([fall])).reset()
    armed = make_environment(make_cfg("env.observe_arms=true").env, FixedFalls([fall])).reset()
    assert plain["observation"].shape == (1, 97) and armed["observation"].shape == (1, 106)
    torch.testing.assert_close(armed["observation"][:, :97], plain["observation"])
    want = torch.tensor([np.radians(fall.arms[j]) for j in COCONTRACTED_JOINTS], dtype=torch.float32)
    torch.testing.assert_close(armed["observation"][0, 97:], want, atol=0.011, rtol=0)  # 0.01 jitter at most


def test_unstable_simulation_raises_a_clear_error():
    from safefall.simulation.env import SimulationUnstableError
    env = FallEnv(FallSampler("forward"), 1, seed=0)
    td = env.reset()
    env.datas[0].qvel[:] = 1e12
    with pytest.raises(SimulationUnstableError, match="unstable in fall 0.*substeps"):
        env.step(td.set("action", torch.zeros(1, 8)))


def test_observed_mass_is_the_drawn_mass_at_reset_and_100_steps_later():
    """Section 4.1.4's total-mass input: each of N training falls reports the mass drawn for it,
    the whole episode long (safefall.make_env, the public entry point, is training's env)."""
    import safefall
    env = safefall.make_env("forward", num_envs=4, seed=0)
    td = env.reset()
    drawn = np.array([f.mass_kg for f in env.base_env.current_falls])
    assert np.ptp(drawn) > 2.0 and drawn.min() >= 70.0 and drawn.max() <= 90.0
    np.testing.assert_allclose(td["mass"][:, 0].numpy(), drawn, rtol=1e-6)
    np.testing.assert_allclose(env.base_env.total_mass(), drawn, rtol=1e-9)
    for _ in range(100):
        td = env.rand_step(td)["next"]
    np.testing.assert_allclose(td["mass"][:, 0].numpy(), drawn, rtol=1e-6)
    assert td["mass"].shape == (4, 1)


def test_test_case_masses_are_observed():
    """T_M- and T_M+ look different to the policy: 70 and 90 kg, and T0 80 kg, in the mass input."""
    cases = test_cases("forward")
    env = FallEnv(FixedFalls(cases), len(cases), control_hz=1000.0, substeps=1)
    td = env.reset()
    mass = dict(zip([c.name for c in cases], td["mass"][:, 0].tolist()))
    assert mass["T_M+"] - mass["T_M-"] == pytest.approx(20.0, abs=1e-3)
    assert mass["T0"] == pytest.approx(80.0, abs=1e-3) and mass["T_M-"] == pytest.approx(70.0, abs=1e-3)
    for _ in range(10):
        td = env.rand_step(td)["next"]
    np.testing.assert_allclose(td["mass"][:, 0].numpy(), [c.mass_kg for c in cases], rtol=1e-6)


def test_a_partial_reset_draws_a_new_mass_only_for_the_reset_fall():
    import safefall
    env = safefall.make_env("forward", num_envs=2, seed=1)
    td = env.reset()
    before = td["mass"].clone()
    td = env.reset(td.set("_reset", torch.tensor([[False], [True]])))
    assert td["mass"][0] == before[0] and td["mass"][1] != before[1]
    np.testing.assert_allclose(env.base_env.total_mass(), td["mass"][:, 0].numpy(), rtol=1e-6)


def test_every_output_is_declared_once():
    """OUTPUTS is the one declaration: the specs and the TensorDict hold exactly its keys."""
    from safefall.simulation.env import OUTPUTS
    env = FallEnv(FallSampler("forward"), 2, seed=0)
    td = env.reset()
    declared = {k for k in OUTPUTS if k != "reward"} | {("impacts", "hit")}
    spec_keys = {k for k in env.observation_spec.keys(True, True)}
    assert declared == spec_keys
    assert declared <= set(td.keys(True, True))
    assert env.reward_spec.shape == (2, OUTPUTS["reward"])


@pytest.mark.parametrize("direction,sign", [("left", 1.0), ("right", -1.0)])
def test_sideways_falls_start_tilted_and_moving_toward_the_pilots_side(direction, sign):
    (t0,) = test_cases(direction)[:1]
    env = FallEnv(FixedFalls([t0]), 1)
    env.reset()
    m, d = env.models[0], env.datas[0]
    up = d.xmat[m.body("pelvis").id].reshape(3, 3)[:, 2]
    assert np.degrees(np.arccos(up[2])) == pytest.approx(10.0) and sign * up[1] > 0 and abs(up[0]) < 1e-9
    np.testing.assert_allclose(d.qvel[:3], [0.0, sign * 0.4, 0.0], atol=1e-12)
    y0 = d.subtree_com[0, 1]
    env.rollout(30, auto_reset=False, tensordict=env.reset())  # random actions for 0.3 s
    assert sign * (d.subtree_com[0, 1] - y0) > 0.05  # the body falls toward that side
