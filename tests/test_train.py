"""Training: end to end, checkpoints and resume, config errors, launchers, the Gymnasium path."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest
import torch
from omegaconf import OmegaConf

from safefall.checkpoint import CheckpointError, load, save_atomic
from safefall.config import ConfigError, validate
from safefall.learning.replay import MirrorAugmentation
from safefall.learning.train import stop_for_time, train
from safefall.simulation.model import ACTUATED_JOINTS

from conftest import ROOT

SMALL = ["agent.hidden_units=32", "agent.batch_size=32", "agent.buffer_size=2000", "train.init_random_steps=100",
         "train.steps_per_batch=10", "env.episode_s=0.3", "env.probe_steps=300", "env.probe_envs=4",
         "wandb.mode=disabled", "train.progress=false", "train.log_every_steps=100", "train.validation_falls=4"]


def small(tmp_path, *extra):
    return SMALL + [f"train.probe_cache_dir={tmp_path / 'cache'}", *extra]


@pytest.fixture
def keep_built(monkeypatch):
    """``keep_built("make_replay_buffer")``: safefall.learning.train's factory of that name keeps what it
    builds in the returned dict, so a test can look inside a training run."""
    import safefall.learning.train as train_module
    built = {}

    def keep(name: str) -> dict:
        make = getattr(train_module, name)

        def wrapped(*args, **kwargs):
            built[name] = make(*args, **kwargs)
            return built[name]

        monkeypatch.setattr(train_module, name, wrapped)
        return built

    return keep


def test_training_runs_end_to_end_and_evaluates_the_policy(make_cfg, tmp_path):
    cfg = make_cfg(*small(tmp_path, "train.steps=300", "train.checkpoint_every_steps=90"))
    run = tmp_path / "run"
    run.mkdir()
    results = train(cfg, run)
    assert results["train"]["steps"] == 300 and results["train"]["updates"] >= 190
    assert results["controller"] == "policy" and len(results["cases"]) == 9
    for name in ("checkpoints/last.pt", "policy.pt", "last_policy.pt", "config.yaml", "results.json", "curve.json",
                 "figures/learning_curve.png"):
        assert (run / name).is_file(), name
    saved = load(run / "checkpoints" / "last.pt")
    assert saved["state"]["frames"] == 300


def test_a_step_budget_off_an_episode_boundary_runs_on_to_the_boundary(make_cfg, tmp_path):
    """The writer stores whole episodes (Eq. 4.1), so train.steps, like the time limit, ends the run at the
    first episode boundary past it: the last validation and checkpoint count every step collected."""
    run = tmp_path / "run"
    run.mkdir()
    results = train(make_cfg(*small(tmp_path, "train.steps=160", "train.validate_every_steps=150",
                                    "train.evaluate_at_end=false")), run)  # 0.3 s episodes: 30 steps
    steps = results["train"]["steps"]
    assert 160 < steps <= 160 + 30
    assert json.loads((run / "curve.json").read_text())["curve"][-1]["env_steps"] == steps
    assert load(run / "checkpoints" / "last.pt")["state"]["frames"] == steps


def test_an_unreadable_provenance_file_is_kept_aside_not_lost(tmp_path):
    from safefall import provenance
    (tmp_path / "provenance.json").write_text("{not json")
    records = provenance.record(tmp_path, "start")
    assert len(records) == 1 and (tmp_path / "provenance.json.unreadable").read_text() == "{not json"


def test_a_saved_policy_reproduces_its_results(make_cfg, tmp_path):
    from safefall.reporting.evaluate import evaluate
    run = tmp_path / "run"
    run.mkdir()
    first = train(make_cfg(*small(tmp_path, "train.steps=150")), run)
    again = evaluate(make_cfg(*small(tmp_path), "task=evaluate", "controller=policy", f"checkpoint={run}"))
    assert again["cases"] == first["cases"]


def test_a_policy_trained_on_the_arm_pose_is_evaluated_with_it(make_cfg, tmp_path):
    """env.observe_arms travels with the run's config: evaluation needs no extra override."""
    from safefall.reporting.evaluate import evaluate
    run = tmp_path / "run"
    run.mkdir()
    first = train(make_cfg(*small(tmp_path, "train.steps=150", "env.observe_arms=true")), run)
    assert load(run / "policy.pt")["input_scale"].numel() == 106
    again = evaluate(make_cfg(*small(tmp_path), "task=evaluate", "controller=policy", f"checkpoint={run}"))
    assert again["cases"] == first["cases"]


def test_the_shipped_policy_is_the_one_best_on_validation_falls(make_cfg, tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    results = train(make_cfg(*small(tmp_path, "train.steps=600", "train.validate_every_steps=150")), run)
    curve = json.loads((run / "curve.json").read_text())["curve"]
    assert [r["env_steps"] for r in curve] == [150, 300, 450, 600]
    best = min(curve, key=lambda r: (r["validation_head_hit_rate"], r["validation_head_velocity_mps"]))
    selected = results["train"]["selected"]
    assert selected["env_steps"] == best["env_steps"]
    shipped, saved = load(run / "policy.pt")["actor"], load(run / "checkpoints" / "last.pt")["state"]["best_actor"]
    assert all(torch.equal(shipped[k], saved[k]) for k in shipped)


def test_a_policy_average_is_what_is_validated_and_shipped(make_cfg, tmp_path):
    """agent.policy_average_tau > 0: policy.pt holds the Polyak average, not the actor that collected."""
    run = tmp_path / "run"
    run.mkdir()
    train(make_cfg(*small(tmp_path, "agent.loss=fused", "train.steps=300", "agent.policy_average_tau=0.01")), run)
    saved = load(run / "checkpoints" / "last.pt")
    average, last = saved["policy_average"], load(run / "last_policy.pt")["actor"]
    assert all(torch.equal(average[k], last[k]) for k in average)
    trained = saved["loss"]["actor_net.0.0.weight"]  # the actor the collector acted with
    assert not torch.equal(average["module.0.module.0.0.weight"], trained)
    best = saved["state"]["best_actor"]
    shipped = load(run / "policy.pt")["actor"]
    assert all(torch.equal(shipped[k], best[k]) for k in shipped)


def test_resuming_with_another_policy_averaging_is_a_clear_error(make_cfg, tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    train(make_cfg(*small(tmp_path, "agent.loss=fused", "train.steps=150")), run)
    with pytest.raises(CheckpointError, match=r"agent\.policy_average_tau"):
        train(make_cfg(*small(tmp_path, "agent.loss=fused", "train.steps=300", "resume=true",
                              "agent.policy_average_tau=0.01")), run)


def test_resuming_with_another_learner_setting_is_a_clear_error_naming_it(make_cfg, tmp_path):
    """The checkpoint fixes the optimiser's rates: a changed agent.lr would do nothing, so it is refused."""
    run = tmp_path / "run"
    run.mkdir()
    train(make_cfg(*small(tmp_path, "agent.loss=fused", "train.steps=150", "train.evaluate_at_end=false")), run)
    with pytest.raises(CheckpointError, match=r"agent\.lr=0\.001 \(the run's: 0\.0001\)"):
        train(make_cfg(*small(tmp_path, "agent.loss=fused", "train.steps=300", "resume=true", "agent.lr=1e-3")), run)
    assert load(run / "checkpoints" / "last.pt")["state"]["frames"] == 150  # nothing computed was lost


def _last_weights(make_cfg, tmp_path, name: str, *extra: str) -> dict:
    """The learner's weights after 300 seeded steps with two validations (plus ``extra`` overrides)."""
    run = tmp_path / name
    run.mkdir()
    train(make_cfg(*small(tmp_path, "seed=3", "agent.loss=manual", "train.steps=300",
                          "train.validate_every_steps=150", "train.evaluate_at_end=false", *extra)), run)
    return load(run / "checkpoints" / "last.pt")["loss"]


def test_a_seed_reproduces_a_training_run(make_cfg, tmp_path):
    """Two runs of one command, validation included, end with the same weights to the bit."""
    weights = [_last_weights(make_cfg, tmp_path, name) for name in ("first", "second")]
    assert weights[0].keys() == weights[1].keys()
    assert all(torch.equal(weights[0][k], weights[1][k]) for k in weights[0])


def test_a_run_started_from_another_takes_its_learner_and_starts_its_own_record(make_cfg, tmp_path):
    """train.init_from: a forward run's networks, average and Adam state start a direction=any run;
    its step count, buffer and validation are its own (60 steps, all random: no update yet)."""
    first, second = tmp_path / "forward", tmp_path / "any"
    first.mkdir()
    second.mkdir()
    averaged = "agent.policy_average_tau=0.01"
    train(make_cfg(*small(tmp_path, "train.steps=150", "train.evaluate_at_end=false", averaged)), first)
    train(make_cfg(*small(tmp_path, "direction=any", "train.steps=60", "train.evaluate_at_end=false", averaged,
                          "agent.lr=1e-3", f"train.init_from={first}")), second)
    was, now = load(first / "checkpoints" / "last.pt"), load(second / "checkpoints" / "last.pt")
    assert all(torch.equal(was["loss"][k], now["loss"][k]) for k in was["loss"])
    assert all(torch.equal(was["policy_average"][k], now["policy_average"][k]) for k in was["policy_average"])
    assert now["state"]["frames"] == 60 and now["state"]["updates"] == 0 and len(now["state"]["curve"]) == 1
    steps = {float(s["step"]) for s in now["optimizer"]["state"].values()}
    assert steps == {float(was["state"]["updates"])}  # Adam's moments came along
    assert now["optimizer"]["param_groups"][0]["lr"] == 1e-3  # but the rates are this run's


@pytest.mark.parametrize("start", ["init_from", "init_actor_from"])
def test_starting_from_a_learner_or_controller_of_another_shape_is_a_clear_error(make_cfg, tmp_path, start):
    first, second = tmp_path / "first", tmp_path / "second"
    first.mkdir()
    second.mkdir()
    train(make_cfg(*small(tmp_path, "train.steps=150", "train.evaluate_at_end=false")), first)
    with pytest.raises(CheckpointError, match=r"agent\.hidden_units"):
        train(make_cfg(*small(tmp_path, "train.steps=40", "agent.hidden_units=16", f"train.{start}={first}")), second)


def test_starting_from_a_run_without_a_checkpoint_is_refused_at_start_up(make_cfg, tmp_path):
    with pytest.raises(ConfigError, match=r"train\.init_from=.*no training checkpoint"):
        validate(make_cfg(f"train.init_from={tmp_path}"))


def _actor_state(path):
    return load(path)["actor"]


def _fine_tune(make_cfg, tmp_path, first: tuple, second: tuple):
    """Train a first run (150 steps, ``first``'s overrides), then a second (``second``'s) started
    from its actor with train.init_actor_from; returns both run folders and the second's results."""
    runs = tmp_path / "first", tmp_path / "second"
    for run in runs:
        run.mkdir()
    train(make_cfg(*small(tmp_path, "train.steps=150", "train.evaluate_at_end=false", *first)), runs[0])
    results = train(make_cfg(*small(tmp_path, "train.evaluate_at_end=false", *second,
                                    f"train.init_actor_from={runs[0]}")), runs[1])
    return *runs, results


@pytest.mark.parametrize("loss", ["torchrl", "manual"])
def test_a_run_started_from_a_controllers_actor_holds_it_through_the_warmup(make_cfg, tmp_path, loss):
    """train.init_actor_from + train.actor_warmup_steps: the shipped actor acts and stays as it was
    (and the temperature with it) while the fresh critics learn."""
    common = (f"agent.loss={loss}", "agent.version=v2")
    first, second, results = _fine_tune(make_cfg, tmp_path, common,
                                        ("train.steps=200", "train.actor_warmup_steps=1000", *common))
    assert results["train"]["updates"] > 50
    was, now = _actor_state(first / "policy.pt"), _actor_state(second / "last_policy.pt")
    assert all(torch.equal(was[k], now[k]) for k in was)
    saved = load(second / "checkpoints" / "last.pt")
    loss_tensors = list(saved["loss"].values())  # the loss's own actor, the one its updates move, is the loaded one
    assert all(any(v.shape == u.shape and torch.equal(v, u) for u in loss_tensors) for v in was.values())
    assert float(saved["loss"]["log_alpha"].exp()) == pytest.approx(1.0 / len(ACTUATED_JOINTS))  # agent.alpha_init 1
    assert saved["optimizer"]["param_groups"][0]["lr"] == 0.0 and saved["optimizer"]["param_groups"][1]["lr"] > 0


def test_past_the_warmup_the_loaded_actor_learns_at_its_configured_rate(make_cfg, tmp_path):
    first, second, _ = _fine_tune(make_cfg, tmp_path, (),
                                  ("train.steps=300", "train.actor_warmup_steps=150", "agent.lr=2e-3"))
    was, now = _actor_state(first / "policy.pt"), _actor_state(second / "last_policy.pt")
    assert not all(torch.equal(was[k], now[k]) for k in was)
    assert load(second / "checkpoints" / "last.pt")["optimizer"]["param_groups"][0]["lr"] == 2e-3


def test_validations_while_the_warmup_holds_the_actor_are_in_the_curve_and_never_selected(make_cfg, tmp_path):
    """They score the loaded actor, not the run: a fine-tune ships the best of what it learned."""
    _, second, _ = _fine_tune(make_cfg, tmp_path, (),
                              ("train.steps=300", "train.actor_warmup_steps=150", "train.validate_every_steps=50"))
    curve = json.loads((second / "curve.json").read_text())
    held = [row for row in curve["curve"] if row["env_steps"] < 150]
    assert held and not any(row["best"] for row in held)
    assert curve["selected"]["env_steps"] >= 150


def test_a_run_learns_on_the_bare_motors_until_the_firmware_switch_and_ships_a_checkpoint_after_it(make_cfg, tmp_path,
                                                                                                   keep_built, monkeypatch):
    """train.firmware_from_steps: the training falls run without env.motor's limits until the switch,
    with them after; validations before it score another env and are never selected."""
    from safefall.simulation.env import FallEnv
    built, limits_on = keep_built("make_environment"), []
    switch = FallEnv.set_firmware
    monkeypatch.setattr(FallEnv, "set_firmware", lambda self, on: (limits_on.append(on), switch(self, on)))
    cfg = make_cfg(*small(tmp_path, "train.steps=300", "train.validate_every_steps=50", "train.firmware_from_steps=150",
                          "env.motor.speed_limit_radps=6", "env.motor.soft_end_deg=8"))
    run = tmp_path / "run"
    run.mkdir()
    train(cfg, run)
    assert limits_on[0] is False and limits_on[-1] is True and limits_on.count(False) >= 10
    assert built["make_environment"].base_env.limits is not None
    curve = json.loads((run / "curve.json").read_text())
    before = [row for row in curve["curve"] if row["env_steps"] < 150]
    assert before and not any(row["best"] for row in before)
    assert curve["selected"]["env_steps"] >= 150


def test_runs_that_differ_only_in_their_firmware_limits_are_the_same_run_before_the_switch(make_cfg, tmp_path):
    """With train.firmware_from_steps, Eq. 4.2's probe measures the bare motors the run starts on,
    so the limits a run will switch to do not change its networks, or anything else, before the switch."""
    learners = []
    for end in (8, 12):
        run = tmp_path / f"end{end}"
        run.mkdir()
        train(make_cfg(*small(tmp_path, "train.steps=150", "train.firmware_from_steps=1000", "train.validate_every_steps=0",
                              "env.motor.speed_limit_radps=6", f"env.motor.soft_end_deg={end}")), run)
        learners.append(load(run / "checkpoints" / "last.pt")["loss"])
    assert learners[0].keys() == learners[1].keys()
    assert all(torch.equal(learners[0][k], learners[1][k]) for k in learners[0])


def test_a_firmware_switch_without_firmware_limits_is_refused(make_cfg):
    with pytest.raises(ConfigError, match=r"train\.firmware_from_steps=.*env\.motor has none"):
        validate(make_cfg("train.firmware_from_steps=1000"))
    with pytest.raises(ConfigError, match=r"train\.firmware_from_steps"):
        validate(make_cfg("train.firmware_from_steps=-1", "env.motor.speed_limit_radps=6"))


def test_starting_from_a_folder_without_a_policy_or_from_two_sources_is_refused(make_cfg, tmp_path):
    with pytest.raises(ConfigError, match=r"train\.init_actor_from=.*no policy\.pt"):
        validate(make_cfg(f"train.init_actor_from={tmp_path}"))
    with pytest.raises(ConfigError, match=r"give one of them"):
        validate(make_cfg(f"train.init_actor_from={ROOT / 'controllers' / 'any'}", f"train.init_from={tmp_path}"))
    with pytest.raises(ConfigError, match=r"train\.actor_warmup_steps"):
        validate(make_cfg("train.actor_warmup_steps=-1"))


def test_a_policy_trained_on_normalised_inputs_reloads_with_them(make_cfg, tmp_path):
    """agent.normalise_inputs is saved in policy.pt: evaluating the folder needs no override."""
    from safefall.reporting.evaluate import evaluate
    run = tmp_path / "run"
    run.mkdir()
    first = train(make_cfg(*small(tmp_path, "train.steps=150", "agent.loss=fused", "agent.normalise_inputs=true")), run)
    assert load(run / "policy.pt")["normalise_inputs"] is True
    again = evaluate(make_cfg(*small(tmp_path), "task=evaluate", "controller=policy", f"checkpoint={run}"))
    assert again["cases"] == first["cases"]


@pytest.mark.parametrize("loss", ["fused", "manual", "crossq"])
def test_the_fused_manual_and_crossq_losses_train_checkpoint_and_resume(make_cfg, tmp_path, loss):
    run = tmp_path / "run"
    run.mkdir()
    version = ["agent.version=v2"] if loss == "crossq" else []
    train(make_cfg(*small(tmp_path, f"agent.loss={loss}", "train.steps=150", *version)), run)
    results = train(make_cfg(*small(tmp_path, f"agent.loss={loss}", "train.steps=300", "resume=true", *version)), run)
    assert results["train"]["steps"] == 300 and len(results["cases"]) == 9
    saved = load(run / "checkpoints" / "last.pt")["loss"]
    assert "q2.mlp.0.weight" in saved
    if loss == "crossq":  # the critics' normalisation statistics travel with the checkpoint
        assert int(saved["q2.mlp.1.num_batches_tracked"]) == results["train"]["updates"]


@pytest.mark.parametrize("loss", ["manual", "torchrl"])
def test_prioritised_replay_trains_on_the_losses_td_errors_and_resumes_with_its_priorities(make_cfg, tmp_path,
                                                                                            keep_built, loss):
    """agent.priority_alpha=0.6: the updates rewrite the priorities of what they drew, and the run
    resumes from its checkpoint with them (TorchRL's SACLoss writes td_error as the fused ones do)."""
    built = keep_built("make_replay_buffer")
    run = tmp_path / "run"
    run.mkdir()
    args = (f"agent.loss={loss}", "agent.version=v2", "agent.priority_alpha=0.6", "train.evaluate_at_end=false")
    train(make_cfg(*small(tmp_path, *args, "train.steps=150")), run)
    q = built["make_replay_buffer"].sampler._q.view(-1)[:len(built["make_replay_buffer"])]
    assert len(q.unique()) > 10  # priorities from TD errors, not all the max priority new transitions get
    saved = load(run / "checkpoints" / "last.pt")["replay_buffer"]["_sampler"]
    assert torch.equal(saved["q"], q[:len(saved["q"])])
    results = train(make_cfg(*small(tmp_path, *args, "train.steps=300", "resume=true")), run)
    assert results["train"]["steps"] == 300


def test_the_strength_curriculum_starts_with_weak_training_falls_and_validates_on_the_full_ranges(make_cfg, tmp_path,
                                                                                                  keep_built):
    """env.falls.strength_curriculum_steps: the training sampler's share of the strength ranges grows
    with the run's environment steps, and the validation falls are 4.1.2's whole ranges."""
    built = keep_built("fall_sampler")
    run = tmp_path / "run"
    run.mkdir()
    train(make_cfg(*small(tmp_path, "env.falls.strength_curriculum_steps=600", "env.falls.strength_curriculum_start=0.2",
                          "train.steps=150", "train.evaluate_at_end=false")), run)
    share = built["fall_sampler"].strength_share
    assert 0.2 < share < 0.2 + 0.8 * 200 / 600
    from safefall.reporting.validation import validation_falls
    cfg = make_cfg(*small(tmp_path, "env.falls.strength_curriculum_steps=600"))
    assert max(f.tilt_deg for f in validation_falls("forward", cfg.env.falls, 64, 20240)) > 5.0 + 0.9 * 10.0


@pytest.mark.parametrize("loss", ["fused", "torchrl"])
def test_the_sequential_update_order_steps_every_network_once_per_update(make_cfg, tmp_path, loss):
    """agent.update_order=sequential: two Adam steps per update, each moving only its own networks."""
    run = tmp_path / "run"
    run.mkdir()
    results = train(make_cfg(*small(tmp_path, f"agent.loss={loss}", "agent.version=v2", "agent.update_order=sequential",
                                    "train.steps=150", "train.evaluate_at_end=false")), run)
    saved = load(run / "checkpoints" / "last.pt")
    steps = {float(s["step"]) for s in saved["optimizer"]["state"].values()}
    assert steps == {float(results["train"]["updates"])} and results["train"]["updates"] > 0


def test_the_learning_rates_decay_with_environment_steps_and_resume_from_the_configured_ones(make_cfg, tmp_path):
    """agent.lr_decay_steps=200: at 150 steps the actor and critics train at 1 - 0.9 * 150/200 of
    their configured rates (the last update's), alpha at its own; resumed past 200, at 0.1 of them."""
    run = tmp_path / "run"
    run.mkdir()
    args = ("agent.lr=1e-3", "agent.critic_lr=2e-3", "agent.lr_decay_steps=200", "agent.lr_decay_to=0.1",
            "train.checkpoint_every_steps=30", "train.evaluate_at_end=false")
    train(make_cfg(*small(tmp_path, *args, "train.steps=150")), run)
    groups = load(run / "checkpoints" / "last.pt")["optimizer"]["param_groups"]
    factor = 1 - 0.9 * 150 / 200
    assert [g["lr"] for g in groups] == pytest.approx([1e-3 * factor, 2e-3 * factor, 3e-4])
    train(make_cfg(*small(tmp_path, *args, "train.steps=300", "resume=true")), run)
    groups = load(run / "checkpoints" / "last.pt")["optimizer"]["param_groups"]
    assert [g["lr"] for g in groups] == pytest.approx([1e-4, 2e-4, 3e-4])


@pytest.mark.parametrize("rewrite", ["true", "false"])
def test_n_step_returns_reach_the_replay_buffer_with_and_without_rewriting(make_cfg, tmp_path, keep_built, rewrite):
    """agent.n_step=3: every stored transition looks 3 steps ahead (fewer at an episode's end)."""
    built = keep_built("make_replay_buffer")
    run = tmp_path / "run"
    run.mkdir()
    train(make_cfg(*small(tmp_path, "agent.loss=fused", "agent.n_step=3", f"agent.rewrite={rewrite}",
                          "train.steps=150", "train.evaluate_at_end=false")), run)
    steps = built["make_replay_buffer"][:]["steps_to_next_obs"].squeeze(-1)
    assert set(steps.unique().tolist()) == {1.0, 2.0, 3.0} and (steps == 3).float().mean() > 0.8


def test_mirror_augmentation_trains_on_the_mirror_twins_of_stored_falls(make_cfg, tmp_path, keep_built):
    """train.mirror_fraction=1: every minibatch is the mirror image of what the buffer holds; the
    buffer itself stores the falls as they happened."""
    built = keep_built("make_replay_buffer")
    run = tmp_path / "run"
    run.mkdir()
    train(make_cfg(*small(tmp_path, "direction=any", "train.mirror_fraction=1.0", "train.steps=150",
                          "train.evaluate_at_end=false")), run)
    buffer = built["make_replay_buffer"]
    mirror = buffer._transform[0]
    assert isinstance(mirror, MirrorAugmentation)
    stored = buffer.storage[:]["observation"]  # the storage itself: indexing the buffer would transform
    sample = buffer.sample()["observation"]
    assert not (sample.unsqueeze(1) == stored.unsqueeze(0)).all(-1).any()  # no stored fall as it was ...
    twins = mirror.observation_mirror(sample)  # ... each the mirror image of one stored fall
    assert (twins.unsqueeze(1) == stored.unsqueeze(0)).all(-1).any(-1).all()


def test_mirror_averaged_selection_validates_and_ships_the_averaged_policy(make_cfg, tmp_path, monkeypatch):
    """train.mirror_average: every validation and the final evaluation act with the policy averaged
    with its mirror image, and the run folder's policy acts averaged when loaded by default."""
    import safefall.learning.train as train_module
    from safefall.reporting.evaluate import load_policy
    made = []

    def recording(*args, **kwargs):
        controller = policy_controller(*args, **kwargs)
        made.append(controller.mirror_average)
        return controller

    policy_controller = train_module.policy_controller
    monkeypatch.setattr(train_module, "policy_controller", recording)
    run = tmp_path / "run"
    run.mkdir()
    results = train(make_cfg(*small(tmp_path, "train.mirror_average=true", "train.steps=150",
                                    "train.validate_every_steps=60")), run)
    assert len(made) >= 3 and all(made)  # two or more validations, then the nine cases
    assert results["mirror_average"] is True
    assert load_policy(run).mirror_average and not load_policy(run, mirror_average=False).mirror_average


def test_validating_the_mirror_averaged_policy_leaves_training_unchanged(make_cfg, tmp_path):
    """train.mirror_average changes what is measured, not what is learned: the same command with and
    without it ends with the same weights to the bit, so their curves compare one set of policies."""
    weights = [_last_weights(make_cfg, tmp_path, f"average-{average}", "direction=any", "train.mirror_fraction=0.5",
                             f"train.mirror_average={average}") for average in ("false", "true")]
    assert all(torch.equal(weights[0][k], weights[1][k]) for k in weights[0])


def test_a_time_limit_ends_training_at_the_next_episode_boundary(make_cfg, tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    results = train(make_cfg(*small(tmp_path, "train.steps=100000", "train.time_limit_min=0.001")), run)
    steps = results["train"]["steps"]
    # env.episode_s=0.3 at 100 Hz: episodes end every 30 steps; which boundary comes first depends on the machine
    assert steps % 30 == 0 and 30 <= steps < 100000
    assert (run / "policy.pt").is_file() and len(results["cases"]) == 9


def test_the_time_limit_reserves_the_next_episode_and_the_closing_validation_and_checkpoint():
    """A run stops at a boundary once one more episode, the closing validation and checkpoint, at
    their last measured durations, would take it past train.time_limit_min; before they are
    measured, at the limit."""
    assert not stop_for_time(3500.0, 3600.0, 5.0, 20.0, 5.0)
    assert stop_for_time(3575.0, 3600.0, 5.0, 20.0, 5.0)
    assert not stop_for_time(3599.0, 3600.0, 0.0, 0.0, 0.0) and stop_for_time(3600.0, 3600.0, 0.0, 0.0, 0.0)


def _run(*args, **kw):
    """run.py in a subprocess, one torch thread (no oversubscription beside the test process)."""
    return subprocess.Popen([sys.executable, "run.py", *args, "threads=1"], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, **kw)


def test_a_killed_run_resumes_to_completion(tmp_path):
    run = tmp_path / "run"
    args = small(tmp_path, "train.steps=1200", "train.checkpoint_every_steps=30", "wandb.mode=offline",
                 f"hydra.run.dir={run}")
    proc = _run(*args, start_new_session=True)
    ckpt = run / "checkpoints" / "last.pt"
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None:
        if ckpt.exists() and load(ckpt)["state"]["frames"] >= 300:
            break
        time.sleep(0.2)
    assert proc.poll() is None, f"run ended before it could be killed:\n{proc.stdout.read()}"
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    killed_at = load(ckpt)["state"]["frames"]
    assert 300 <= killed_at < 1200 and not (run / "results.json").exists()
    wandb_id = load(ckpt)["state"]["wandb_id"]
    resumed = _run(*args, "resume=true")
    out, _ = resumed.communicate(timeout=600)
    assert resumed.returncode == 0, out
    assert f"resumed {ckpt} at {killed_at} environment steps" in out
    results = json.loads((run / "results.json").read_text())
    assert results["train"]["steps"] == 1200
    final = load(ckpt)["state"]
    assert final["frames"] == 1200 and final["wandb_id"] == wandb_id
    assert final["updates"] == pytest.approx(1200 - 100, abs=10)


def test_resuming_under_a_spent_time_limit_is_a_clear_error_naming_the_minutes(make_cfg, tmp_path):
    """train.time_limit_min counts the whole run's wall-clock across resumes, so resuming under the
    limit the run already spent is refused, with the minutes run; the checkpoint is left as it was."""
    run = tmp_path / "run"
    run.mkdir()
    args = ("agent.loss=fused", "train.steps=300", "train.time_limit_min=0.001", "train.evaluate_at_end=false")
    train(make_cfg(*small(tmp_path, *args)), run)
    frames = load(run / "checkpoints" / "last.pt")["state"]["frames"]
    with pytest.raises(CheckpointError, match=r"train\.time_limit_min=0\.001 is already spent: .* has run 0\.\d min"):
        train(make_cfg(*small(tmp_path, *args, "resume=true")), run)
    assert load(run / "checkpoints" / "last.pt")["state"]["frames"] == frames


def test_resume_without_a_checkpoint_is_a_clear_error(tmp_path):
    proc = _run(*small(tmp_path, "train.steps=100", "resume=true", f"hydra.run.dir={tmp_path / 'empty'}"))
    out, _ = proc.communicate(timeout=120)
    assert proc.returncode != 0 and "checkpoint not found" in out


def test_a_corrupt_checkpoint_is_a_clear_error(tmp_path):
    bad = tmp_path / "last.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="corrupt or not a safefall checkpoint"):
        load(bad)


def test_checkpoints_are_written_atomically(tmp_path, monkeypatch):
    path = tmp_path / "c.pt"
    save_atomic({"x": torch.ones(2)}, path)

    def boom(*a, **k):
        raise OSError("disk full")
    monkeypatch.setattr(torch, "save", boom)
    with pytest.raises(OSError):
        save_atomic({"x": torch.zeros(2)}, path)
    assert load(path)["x"].sum() == 2  # the old checkpoint is intact
    assert [p.name for p in tmp_path.iterdir()] == ["c.pt"]  # no temporary left behind


@pytest.mark.parametrize("override,key", [
    ("agent.buffer_size=-1", "agent.buffer_size"),
    ("agent.batch_size=0", "agent.batch_size"),
    ("agent.rewrite_lambda=2", "agent.rewrite_lambda"),
    ("agent.policy_average_tau=-0.1", "agent.policy_average_tau"),
    ("train.steps=0", "train.steps"),
    ("wandb.mode=cloud", "wandb.mode"),
])
def test_bad_training_config_names_the_key(make_cfg, override, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        validate(make_cfg(override))


def test_a_missing_value_is_named(make_cfg):
    from omegaconf import MISSING, OmegaConf
    cfg = make_cfg()
    OmegaConf.update(cfg, "direction.min_entropy", MISSING)
    with pytest.raises(ConfigError, match="missing value for direction.min_entropy"):
        validate(cfg)


def test_policy_evaluation_needs_a_checkpoint(make_cfg):
    with pytest.raises(ConfigError, match="controller=policy needs checkpoint"):
        validate(make_cfg("task=evaluate", "controller=policy"))


def test_thesis_preset_sets_the_thesis_step_counts(make_cfg):
    assert make_cfg("preset=thesis").train.steps == 874400
    assert make_cfg("preset=thesis", "direction=backward").train.steps == 1714400
    assert make_cfg("direction=backward").direction.min_entropy == -0.5


def test_fast_backward_preset_is_the_forward_learner_with_mirror_caps_and_decay_on_the_thesis_task(make_cfg):
    """preset=fast direction=backward (controllers/backward): forward's learner (the textbook SAC v2
    of issue 16, 8 falls, 2 x 128, the policy average) and its training budget, on the autograd
    loss with CAPS 0.05 / 0.05, the actor's and critics' rates decayed to a tenth over 300,000
    steps, half of every minibatch mirrored, the mirror-averaged policy selected, and the thesis's
    code's 4.8 Hz action filter; the reward (no torso-tilt cost), the falls and the rewriting stay
    the thesis's."""
    fast, forward, thesis = make_cfg("preset=fast", "direction=backward"), make_cfg("preset=fast"), make_cfg("direction=backward")
    assert (fast.agent.loss, fast.agent.caps_temporal, fast.agent.caps_spatial) == ("fused", 0.05, 0.05)
    assert (fast.agent.lr_decay_steps, fast.agent.lr_decay_to) == (300_000, 0.1) and forward.agent.lr_decay_steps == 0
    assert (fast.train.mirror_fraction, fast.train.mirror_average) == (0.5, True)
    for key in set(fast.agent) - {"loss", "caps_temporal", "caps_spatial", "lr_decay_steps"}:
        assert fast.agent[key] == forward.agent[key], key
    for key in set(fast.train) - {"mirror_fraction", "mirror_average"}:
        assert fast.train[key] == forward.train[key], key
    assert fast.train.time_limit_min == 55 and fast.env.num_envs == 8 and fast.train.updates_per_step == 0.25
    assert (fast.agent.version, fast.agent.buffer_size) == ("v2", 1_000_000)
    assert thesis.agent.version == "v1" and thesis.agent.buffer_size == 20000
    for key in ("alpha_lr", "gamma", "tau", "rewrite", "rewrite_lambda", "rewrite_horizon", "input_scaled_init"):
        assert fast.agent[key] == thesis.agent[key], key
    assert fast.env.reward == thesis.env.reward and fast.env.falls == thesis.env.falls
    assert fast.env.lowpass_cutoff_hz == 4.8 and thesis.env.lowpass_cutoff_hz == forward.env.lowpass_cutoff_hz == 30.0


def test_fast_preset_adds_only_the_torso_tilt_cost_to_the_forward_reward(make_cfg):
    fast, thesis = make_cfg("preset=fast"), make_cfg()
    assert fast.env.reward.upright > 0 and thesis.env.reward.upright == 0
    fast.env.reward.upright = 0.0
    assert fast.env.reward == thesis.env.reward


def test_fast_forward_preset_trains_on_the_thesis_falls_with_the_textbook_learner(make_cfg):
    """preset=fast direction=forward (controllers/forward, corrected simulation): 4.1.2's uniform
    falls, no mixes, with a curriculum over their strength that ends at 300,000 steps, half of every
    minibatch mirrored and the mirror-averaged policy selected (none in the thesis); the textbook
    SAC v2 learner of issue 16; the rewriting stays the thesis's."""
    fast, thesis = make_cfg("preset=fast"), make_cfg()
    assert (fast.train.mirror_fraction, fast.train.mirror_average) == (0.5, True)
    assert (thesis.train.mirror_fraction, thesis.train.mirror_average) == (0.0, False)
    assert (fast.env.falls.strength_curriculum_steps, fast.env.falls.strength_curriculum_start) == (300_000, 0.25)
    assert thesis.env.falls.strength_curriculum_steps == 0
    fast.env.falls.strength_curriculum_steps = 0
    assert fast.env.falls == thesis.env.falls
    assert (fast.agent.version, fast.agent.lr, fast.agent.critic_lr, fast.agent.buffer_size) == ("v2", 3e-4, 1e-3, 1_000_000)
    for key in ("alpha_lr", "gamma", "tau", "rewrite", "rewrite_lambda", "rewrite_horizon", "input_scaled_init"):
        assert fast.agent[key] == thesis.agent[key], key


def test_fast_any_preset_is_the_forward_configuration_for_longer_with_the_mirror(make_cfg):
    """preset=fast direction=any (issue 18) trains forward's learner and reward over the full
    circle, for up to issue 18's 120 minutes instead of 55, with half of every minibatch mirrored as
    forward's, selected on the policy alone, and without forward's strength curriculum (worse on the
    full circle, docs/experiments.md)."""
    whole, forward = make_cfg("preset=fast", "direction=any"), make_cfg("preset=fast")
    assert (whole.env.falls.strength_curriculum_steps, forward.env.falls.strength_curriculum_steps) == (0, 300_000)
    whole.env.falls.strength_curriculum_steps = forward.env.falls.strength_curriculum_steps
    assert whole.agent == forward.agent and whole.env == forward.env
    assert 55 < whole.train.time_limit_min <= 120
    assert (forward.train.mirror_fraction, whole.train.mirror_fraction) == (0.5, 0.5)
    assert (forward.train.mirror_average, whole.train.mirror_average) == (True, False)
    whole.train.time_limit_min, whole.train.mirror_average = forward.train.time_limit_min, True
    assert whole.train == forward.train


@pytest.mark.parametrize("direction", ["left", "right"])
def test_fast_sideways_presets_are_the_forward_configuration(make_cfg, direction):
    """preset=fast direction=left/right (issue 18's directional sideways controllers) train
    forward's learner, reward and time limit, so they compare with controllers/forward as equals; the
    strength curriculum stays forward's alone, as their runs trained without it, and so does the
    mirror, which a sideways direction refuses (its mirror image is the other side)."""
    side, forward = make_cfg("preset=fast", f"direction={direction}"), make_cfg("preset=fast")
    assert side.env.falls.strength_curriculum_steps == 0
    assert (side.train.mirror_fraction, side.train.mirror_average) == (0.0, False)
    side.env.falls.strength_curriculum_steps = forward.env.falls.strength_curriculum_steps
    side.train.mirror_fraction, side.train.mirror_average = forward.train.mirror_fraction, forward.train.mirror_average
    assert side.agent == forward.agent and side.env == forward.env and side.train == forward.train
    assert side.direction.name == direction


def test_a_command_line_override_beats_the_fast_presets_forward_part(make_cfg):
    assert make_cfg("preset=fast", "env.reward.upright=0").env.reward.upright == 0


def test_the_fast_presets_forward_part_can_be_left_out(make_cfg):
    """`'~preset_direction'` composes the fast preset as the pre-U10 forward runs used it."""
    cfg = make_cfg("preset=fast", "~preset_direction")
    assert cfg.env.reward.upright == 0 and cfg.agent.hidden_units == 256 and cfg.train.time_limit_min == 50


@pytest.mark.parametrize("preset,direction,folder", [
    ("fast_firmware", "forward", "forward"),
    ("fast", "forward", "curves/forward-v2-shipped-curriculum-mirror-s2"),  # fast_firmware's start
    ("fast", "backward", "backward")])
def test_a_preset_is_the_configuration_that_trained_the_shipped_controller(make_cfg, preset, direction, folder):
    """`python run.py preset=P direction=D` retrains the shipped controller: every setting in its
    config.yaml is what the preset composes, and a key added since is at its default. How long the
    run went (train.steps, train.time_limit_min) may differ where it was resumed to more steps
    (`resume=true`, which may change nothing else); its curve.json says how far it went."""
    preset = OmegaConf.to_container(make_cfg(f"preset={preset}", f"direction={direction}"))
    default = OmegaConf.to_container(make_cfg(f"direction={direction}"))
    shipped = OmegaConf.to_container(OmegaConf.load(ROOT / "controllers" / folder / "config.yaml"))
    how_long_and_how_reported = {"progress", "steps", "time_limit_min"}  # train keys a resume may change
    for section in ("agent", "env", "train", "direction"):
        got, want, base = _flat(preset[section]), _flat(shipped[section]), _flat(default[section])
        for key in set(got) - (how_long_and_how_reported if section == "train" else set()):
            assert got[key] == want.get(key, base[key]), f"{section}.{key}"


def test_the_firmware_preset_starts_from_a_shipped_folder_and_refuses_other_directions(make_cfg):
    """preset=fast_firmware fine-tunes a kept controller under firmware limits; it has a forward part
    only, and a direction without one is refused instead of training the bare fast preset."""
    from safefall.tasks import check_preset_direction

    cfg = make_cfg("preset=fast_firmware", "direction=forward")
    assert (ROOT / cfg.train.init_actor_from / "policy.pt").is_file()
    assert cfg.env.motor.speed_limit_radps == 6.0 and cfg.env.motor.speed_limit_band_radps == 2.0
    check_preset_direction("fast_firmware", "forward")
    check_preset_direction("fast", "backward")
    with pytest.raises(ConfigError, match=r"direction=backward; valid directions: \['forward'\]"):
        check_preset_direction("fast_firmware", "backward")


def _flat(tree: dict, prefix: str = "") -> dict:
    out = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            out.update(_flat(value, f"{prefix}{key}."))
        else:
            out[prefix + key] = value
    return out


def test_gymnasium_task_trains_without_rewriting(make_cfg, tmp_path, keep_built):
    """env=gym: SAC learns from the task's own reward. Every stored Pendulum-v1 reward is
    -(theta^2 + 0.1 theta_dot^2 + 0.001 u^2) of its own observation and action: nothing rewrote it."""
    import numpy as np

    built = keep_built("make_replay_buffer")
    run = tmp_path / "run"
    run.mkdir()
    cfg = make_cfg("env=gym", "env.id=Pendulum-v1", "env.probe_steps=200", "train.steps=400",
                   "train.init_random_steps=200", "agent.hidden_units=32", "agent.batch_size=32",
                   "wandb.mode=disabled", "train.progress=false", f"train.probe_cache_dir={tmp_path}")
    results = train(cfg, run)
    assert results["train"]["steps"] == 400 and results["train"]["episodes"] == 2
    data = built["make_replay_buffer"][:400]
    obs, u = data["observation"].double(), data["action"].double().reshape(-1)
    theta = torch.atan2(obs[:, 1], obs[:, 0])
    expected = -(theta ** 2 + 0.1 * obs[:, 2] ** 2 + 0.001 * u.clamp(-2, 2) ** 2)
    np.testing.assert_allclose(data["next", "reward"].double().reshape(-1).numpy(), expected.numpy(), rtol=1e-4,
                               atol=1e-5)


def test_multirun_on_the_submitit_local_launcher(tmp_path):
    proc = _run("-m", "hydra/launcher=submitit_local", "task=evaluate", "controller=freed", "env.episode_s=0.02",
                "direction=forward,backward", f"hydra.sweep.dir={tmp_path / 'sweep'}")
    out, _ = proc.communicate(timeout=300)
    assert proc.returncode == 0, out
    results = sorted((tmp_path / "sweep").rglob("results.json"))
    assert len(results) == 2
    assert {json.loads(p.read_text())["direction"] for p in results} == {"forward", "backward"}


def test_the_buffer_holds_the_rewards_eq_4_1_rewrites_from_each_logged_episode(make_cfg, tmp_path, keep_built):
    """A training run's replay buffer: every stored reward is r_imm,t + sum_k lambda^k r_fut,t+k /
    sum_k lambda^k over its own episode's logged reward parts (lambda 0.98, T 20), computed here
    term by term, and every transition of a finished episode is there."""
    built = keep_built("make_replay_buffer")
    run = tmp_path / "run"
    run.mkdir()
    train(make_cfg(*small(tmp_path, "train.steps=150", "train.evaluate_at_end=false", "train.validate_every_steps=0")),
          run)
    buffer = built["make_replay_buffer"]
    data = buffer[: len(buffer)]
    traj = data["collector", "traj_ids"].reshape(-1)
    lam, horizon = 0.98, 20
    weights = [lam ** k for k in range(horizon + 1)]
    episodes = traj.unique()
    assert len(buffer) == 150 and len(episodes) == 5  # five 30-step falls, all finished
    for ep in episodes:
        idx = (traj == ep).nonzero().reshape(-1)
        fut = data["next", "reward_future"][idx].reshape(-1).tolist()
        imm = data["next", "reward_immediate"][idx].reshape(-1).tolist()
        stored = data["next", "reward"][idx].reshape(-1)
        assert len(idx) == 30 and bool(data["next", "done"][idx[-1]])
        for t in range(len(idx)):
            expected = imm[t] + sum(w * fut[t + k] for k, w in enumerate(weights) if t + k < len(fut)) / sum(weights)
            assert float(stored[t]) == pytest.approx(expected, rel=1e-5, abs=1e-7)


def test_a_resumed_run_matches_an_uninterrupted_one(make_cfg, tmp_path):
    """Killed at 150 steps and resumed to 300, a run ends with the counters and the validation at
    300 steps of the same run made in one go."""
    args = ("train.steps=300", "train.validate_every_steps=150", "train.checkpoint_every_steps=30",
            "train.evaluate_at_end=false")
    whole, parts = tmp_path / "whole", tmp_path / "parts"
    whole.mkdir()
    parts.mkdir()
    train(make_cfg(*small(tmp_path, *args)), whole)
    train(make_cfg(*small(tmp_path, *args[1:], "train.steps=150")), parts)
    train(make_cfg(*small(tmp_path, *args, "resume=true")), parts)
    a, b = load(whole / "checkpoints" / "last.pt")["state"], load(parts / "checkpoints" / "last.pt")["state"]
    assert (a["frames"], a["updates"], a["episodes"]) == (b["frames"], b["updates"], b["episodes"]) == (300, a["updates"], 10)
    drop = ("wall_clock_s", "elapsed_s")
    rows = [[{k: v for k, v in r.items() if k not in drop} for r in s["curve"]] for s in (a, b)]
    assert [r["env_steps"] for r in rows[0]] == [150, 300]
    assert rows[0] == rows[1]


def test_a_run_records_the_machine_it_ran_on_once_per_start_and_resume(make_cfg, tmp_path):
    """provenance.json: seeds reproduce per machine, so each start and resume says where it ran."""
    args = ("train.validate_every_steps=0", "train.checkpoint_every_steps=30", "train.evaluate_at_end=false")
    run = tmp_path / "run"
    run.mkdir()
    train(make_cfg(*small(tmp_path, *args, "train.steps=150")), run)
    train(make_cfg(*small(tmp_path, *args, "train.steps=200", "resume=true")), run)
    records = json.loads((run / "provenance.json").read_text())
    assert [r["event"] for r in records] == ["start", "resume"]
    assert records[0]["torch"] == torch.__version__ and records[0]["cpu"] and records[0]["torch_cpu_capability"]


def test_env_gym_defaults_to_the_textbook_sac(make_cfg):
    """conf/env_agent/gym.yaml: SAC v2 with CleanRL's hyperparameters for Gymnasium tasks; the fall
    task keeps the thesis's v1 and Table 1."""
    gym, fall = make_cfg("env=gym"), make_cfg()
    assert (gym.agent.version, gym.agent.lr, gym.agent.critic_lr, gym.agent.batch_size, gym.agent.tau,
            gym.agent.hidden_units, gym.agent.input_scaled_init) == ("v2", 3e-4, 1e-3, 256, 0.005, 256, False)
    assert (fall.agent.version, fall.agent.lr, fall.agent.critic_lr, fall.agent.batch_size) == ("v1", 1e-4, None, 128)
    assert gym.direction.min_entropy == -1.0 and fall.direction.min_entropy == 0.0
    # the textbook's schedule: alpha from 1 on the summed log-probability, the policy current at every step
    assert (gym.agent.alpha_scale, gym.train.steps_per_batch) == ("summed", 1)
    assert (fall.agent.alpha_scale, fall.train.steps_per_batch) == ("per_actuator", 10)
    validate(gym)


def test_min_entropy_is_honoured_on_a_gymnasium_task(make_cfg, tmp_path, keep_built):
    """direction.min_entropy=-0.5 with env=gym sets the target entropy (it used to be ignored)."""
    built = keep_built("make_loss_module")
    run = tmp_path / "run"
    run.mkdir()
    train(make_cfg("env=gym", "env.id=Pendulum-v1", "env.probe_steps=200", "train.steps=210",
                   "train.init_random_steps=200", "agent.hidden_units=16", "agent.batch_size=16",
                   "direction.min_entropy=-0.5", "wandb.mode=disabled", "train.progress=false",
                   f"train.probe_cache_dir={tmp_path}"), run)
    loss, _ = built["make_loss_module"]
    assert float(loss.target_entropy) == pytest.approx(-0.5)  # one action dimension


def test_atomic_writes_get_the_permissions_of_an_ordinary_file(tmp_path):
    import os

    from safefall.checkpoint import write_json_atomic

    umask = os.umask(0o022)
    try:
        mode = write_json_atomic(tmp_path / "r.json", {"a": 1}).stat().st_mode & 0o777
    finally:
        os.umask(umask)
    assert mode == 0o644  # not mkstemp's 0600


def test_a_joint_speed_cost_with_firmware_but_no_firmware_limits_is_refused(make_cfg):
    with pytest.raises(ConfigError, match=r"env\.reward\.joint_speed_with_firmware.*env\.motor has none"):
        validate(make_cfg("env.reward.joint_speed=0.001", "env.reward.joint_speed_with_firmware=true"))
    validate(make_cfg("env.reward.joint_speed=0.001", "env.reward.joint_speed_with_firmware=true",
                      "env.motor.speed_limit_radps=6"))
