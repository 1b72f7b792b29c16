"""Train one controller with SAC and the Eq. 4.1 reward rewriting (chapter 3, section 4.1.1).

Reads top-down like TorchRL's sota SAC script: environment, agent, loss, buffer, collector,
then the loop: collect a batch, write it (the writer rewrites finished episodes), one SAC
update per environment step, log, and at episode boundaries validate and checkpoint. Every
``train.validate_every_steps`` the policy's mean action (with ``train.mirror_average``, its mean with
its mirror image) is scored on validation falls
(:mod:`safefall.reporting.validation`); the best one is the policy that ships. With
``agent.policy_average_tau > 0`` that policy is a Polyak average of the actor's weights
(:class:`safefall.learning.agent.PolicyAverage`), not the actor the collector acts with. At the end it is evaluated on
the nine test cases at 1 kHz and everything lands in the run directory: ``checkpoints/last.pt``,
``policy.pt`` (validation-selected), ``last_policy.pt``, ``config.yaml``, ``results.json``,
``curve.json`` and ``figures/learning_curve.png``.
"""

from __future__ import annotations

import random
import time
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import OmegaConf
from tensordict import TensorDictBase

from safefall import checkpoint as ckpt, provenance
from safefall.checkpoint import write_json_atomic
from safefall.learning.agent import (UPDATE_ORDERS, ActorWarmup, LearningRateDecay, PolicyAverage, loss_phases,
                                    make_loss_module, make_optimizer, make_sac_agent)
from safefall.config import fall_sampler, without_firmware
from safefall.reporting.evaluate import evaluate, format_table, policy_controller
from safefall.reporting.plots import learning_curve_figure, save as save_figure
from safefall.reporting.validation import Score, Validator
from safefall.learning.factory import (fall_input_scale, gym_input_scale, make_collector, make_environment,
                              make_gym_environment)
from safefall.learning.demos import MixedSampler, demo_buffer, demo_split
from safefall.learning.logger import Logger, Progress
from safefall.reporting.plots import evaluation_figures
from safefall.learning.replay import (MirrorAugmentation, RewardRewritingWriter, buffer_state, is_prioritised,
                                     load_buffer_state, make_replay_buffer, prioritised_update)
from safefall.simulation.env import policy_observation_keys
from safefall.simulation.symmetry import action_mirror, observation_mirror
from safefall.simulation.reward import TERMS

#: What the replay buffer keeps of a transition (plus what the writer needs to rewrite it).
STORED_KEYS = ("observation", "action", ("next", "observation"), ("next", "reward"), ("next", "done"),
               ("next", "terminated"))
EPISODE_KEYS = (("collector", "traj_ids"),)  # what the writer groups episodes by (rewriting or n-step)
REWRITE_KEYS = (("next", "reward_future"), ("next", "reward_immediate"))


def train(cfg: Any, run_dir: Path) -> dict[str, Any]:
    fall = cfg.env.kind == "fall"
    device = torch.device(cfg.device)
    torch.manual_seed(cfg.seed)
    random.seed(cfg.seed)

    # ---- environment and agent ------------------------------------------------------------
    firmware_from = int(cfg.train.get("firmware_from_steps", 0))  # the firmware limits' switch (0 = always on)
    bare_env = without_firmware(cfg.env) if fall and firmware_from > 0 else None  # the env before the switch
    if fall:
        falls = fall_sampler(cfg.direction.name, cfg.env)  # the training falls (and their strength curriculum)
        falls.set_progress(0)
        env = make_environment(cfg.env, falls, episode_sums=True, record_head_acceleration=False, seed=cfg.seed)
        # Eq. 4.2's scales come from the motors the run starts on: with train.firmware_from_steps the
        # bare ones, so runs that differ only in their firmware limits share the phase before the switch.
        input_scale = fall_input_scale(bare_env if bare_env is not None else cfg.env,
                                       cache_dir=cfg.train.probe_cache_dir)
        min_entropy = float(cfg.direction.min_entropy)
    else:
        env = make_gym_environment(cfg.env, seed=cfg.seed)
        input_scale = gym_input_scale(cfg.env, cache_dir=cfg.train.probe_cache_dir)
        min_entropy = float(cfg.direction.min_entropy)  # -1 per action dimension by default (conf/env_agent/gym.yaml)
    action_spec = env.action_spec_unbatched
    actor, qvalue, value = make_sac_agent(action_spec, input_scale, cfg.agent, device)
    loss, target_update = make_loss_module(actor, qvalue, value, cfg.agent, int(action_spec.shape[-1]), min_entropy,
                                            input_scale)
    optimizer = make_optimizer(loss, cfg.agent)
    lr_decay = LearningRateDecay(optimizer, int(cfg.agent.lr_decay_steps), float(cfg.agent.lr_decay_to))
    warmup = ActorWarmup(optimizer, int(cfg.train.get("actor_warmup_steps", 0)))  # after train.init_actor_from
    average = PolicyAverage(actor, float(cfg.agent.policy_average_tau))  # what is validated and shipped
    rewrite, n_step = fall and bool(cfg.agent.rewrite), int(cfg.agent.get("n_step", 1))

    def make_writer() -> RewardRewritingWriter | None:  # one per buffer: a writer holds its pending episodes
        return (RewardRewritingWriter(cfg.agent.rewrite_lambda, cfg.agent.rewrite_horizon, n_step=n_step,
                                      gamma=float(cfg.agent.gamma), rewrite=rewrite) if rewrite or n_step > 1 else None)

    writer = make_writer()
    use_demos = fall and bool(cfg.train.get("demos"))  # oracle demonstrations in every minibatch (RLPD)
    n_online, n_demo = (demo_split(float(cfg.train.demo_fraction), int(cfg.agent.batch_size)) if use_demos
                        else (int(cfg.agent.batch_size), 0))
    mirror = None
    if fall and float(cfg.train.get("mirror_fraction", 0.0)) > 0:  # symmetry augmentation (not in the thesis)
        humanoid = env.base_env.humanoid
        mirror = MirrorAugmentation(observation_mirror(humanoid, policy_observation_keys(bool(cfg.env.observe_arms))),
                                    action_mirror(humanoid), float(cfg.train.mirror_fraction))
    buffer = make_replay_buffer(cfg.agent.buffer_size, n_online, writer, transform=mirror,
                                priority_alpha=float(cfg.agent.get("priority_alpha", 0.0)),
                                priority_beta=float(cfg.agent.get("priority_beta", 0.4)))
    keep = STORED_KEYS + (EPISODE_KEYS if writer is not None else ()) + (REWRITE_KEYS if rewrite else ())
    sampler, demo_info = buffer, None  # what each update's minibatch comes from
    prioritised = is_prioritised(buffer)
    if use_demos:
        demos, kept, offered = demo_buffer(cfg, keep, make_writer(), seed=cfg.seed + 7919, batch_size=n_demo)
        sampler = MixedSampler(buffer, demos)
        demo_info = {"file": str(cfg.train.demos), "falls": kept, "head_safe_in_file": offered,
                     "transitions": len(demos), "per_minibatch": n_demo}
        print(f"demonstrations: {kept} of the {offered} head-safe oracle falls in {cfg.train.demos} stayed head-safe "
              f"in the training env ({len(demos)} transitions, {n_demo} of every {cfg.agent.batch_size})")

    # ---- state: fresh or resumed -------------------------------------------------------------
    state = {"frames": 0, "updates": 0, "episodes": 0, "elapsed_s": 0.0, "wandb_id": None,
             "window": {"head_hit": [], "head_velocity": [], "return": []}, "curve": [], "best": None,
             "best_actor": None}
    last = ckpt.training_checkpoint(run_dir)
    if cfg.resume:
        check_resume_config(run_dir / "config.yaml", cfg)
        saved = ckpt.load(last)
        _restore(saved, loss, optimizer, buffer, env, state)
        try:
            average.load_state_dict(saved.get("policy_average"))
        except ValueError as e:
            raise ckpt.CheckpointError(f"{last}: {e}") from None
        limit, ran_min = cfg.train.time_limit_min, state["elapsed_s"] / 60.0
        if limit is not None and ran_min >= float(limit):
            # The limit counts the whole run's wall-clock: resumed under a spent one, the run would train
            # one more batch and redo its end evaluation, which is not what a resume is asked for.
            raise ckpt.CheckpointError(
                f"train.time_limit_min={limit} is already spent: {last} has run {ran_min:.1f} min (the limit counts "
                f"the whole run's wall-clock, across resumes); pass a train.time_limit_min above {ran_min:.1f} to "
                f"continue it, e.g. {ran_min + 50:.0f} for 50 more minutes")
        print(f"resumed {last} at {state['frames']} environment steps, {state['updates']} updates")
    elif last.exists():
        raise ckpt.CheckpointError(f"{run_dir} already holds a checkpoint ({last}); pass resume=true to continue it "
                                   "or choose a new hydra.run.dir")
    elif cfg.train.get("init_from"):
        start_from(cfg.train.init_from, loss, optimizer, average)
        print(f"learner weights from {cfg.train.init_from}; replay buffer, step counts and validation start fresh")
    elif cfg.train.get("init_actor_from"):
        start_actor_from(cfg.train.init_actor_from, actor, average)
        print(f"actor from {cfg.train.init_actor_from}; critics and temperature fresh, the actor held for "
              f"{warmup.steps} steps while they learn")
    OmegaConf.save(cfg, run_dir / "config.yaml", resolve=True)
    provenance.record(run_dir, "resume" if cfg.resume else "start")  # seeds reproduce per machine
    logger = Logger(cfg, run_dir, resume_id=state["wandb_id"])
    state["wandb_id"] = logger.run_id
    window = {k: deque(v, maxlen=cfg.train.metrics_window) for k, v in state["window"].items()}
    validator = Validator(cfg) if fall and cfg.train.validate_every_steps > 0 else None
    update = make_update(loss, optimizer, target_update, compile=bool(cfg.agent.compile),
                         order=str(cfg.agent.update_order))

    total = int(cfg.train.steps)
    remaining = total - state["frames"]
    if fall:
        falls.set_progress(state["frames"])  # a resumed run's curriculum goes on where it was
        env.base_env.set_firmware(state["frames"] >= firmware_from)
    # Endless: the loop below is the one place that stops (train.steps or the time limit, at the first
    # episode boundary past it when the writer holds whole episodes back for Eq. 4.1).
    collector = make_collector(env, actor, steps_per_batch=int(cfg.train.steps_per_batch), total_frames=-1,
                               init_random_frames=max(0, int(cfg.train.init_random_steps) - state["frames"]),
                               device=device) if remaining > 0 else None

    # ---- the loop ----------------------------------------------------------------------------
    progress = Progress(total, state["frames"], enabled=cfg.train.progress)
    sums: dict[str, float] = {}
    n_logged = 0
    update_debt = 0.0
    last_log = state["frames"]
    last_ckpt = state["frames"]
    last_val = state["curve"][-1]["env_steps"] if state["curve"] else 0
    time_limit_s = None if cfg.train.time_limit_min is None else 60.0 * float(cfg.train.time_limit_min)
    t_start = time.perf_counter() - state["elapsed_s"]
    t_log, frames_log, updates_log = time.perf_counter(), state["frames"], state["updates"]
    t_boundary, episode_wall_s, validation_wall_s, checkpoint_wall_s = None, 0.0, 0.0, 0.0  # the time limit's reserve (stop_for_time)
    for data in () if collector is None else collector:  # not `or`: an endless collector has no len()
        frames = data.batch_size.numel()
        state["frames"] += frames
        if fall:
            falls.set_progress(state["frames"])  # the next resets' fall strength (env.falls.strength_curriculum_*)
            env.base_env.set_firmware(state["frames"] >= firmware_from)  # train.firmware_from_steps
        _episode_stats(data, fall, window, state)
        buffer.extend(data.reshape(-1).select(*keep).to("cpu"))
        if state["frames"] >= cfg.train.init_random_steps and len(buffer) >= cfg.agent.batch_size:
            update_debt += frames * float(cfg.train.updates_per_step)
            n_updates, update_debt = int(update_debt), update_debt - int(update_debt)
            lr_decay.apply(state["frames"])
            warmup.apply(state["frames"])
            for _ in range(n_updates):
                if prioritised:  # the batch carries its importance weights; the loss writes back td_error
                    out = prioritised_update(buffer, update, device)
                else:
                    out = update(sampler.sample().to(device))
                average.update()
                for k, v in out.items():
                    sums[k] = sums.get(k, 0.0) + v
                n_logged += 1
            state["updates"] += n_updates
        progress.update(frames, window)
        at_boundary = writer is None or writer.pending_transitions == 0
        if at_boundary and t_boundary is not None:
            episode_wall_s = time.perf_counter() - t_boundary
        # a validation or checkpoint due at this boundary runs before the next episode: reserved twice
        due_val = validator is not None and state["frames"] - last_val >= cfg.train.validate_every_steps
        due_ckpt = state["frames"] - last_ckpt >= cfg.train.checkpoint_every_steps
        out_of_time = time_limit_s is not None and stop_for_time(
            time.perf_counter() - t_start, time_limit_s, episode_wall_s,
            validation_wall_s * (1 + due_val), checkpoint_wall_s * (1 + due_ckpt))
        done = at_boundary and (state["frames"] >= total or out_of_time)
        if state["frames"] - last_log >= cfg.train.log_every_steps or done:
            now = time.perf_counter()
            metrics = _summary(sums, n_logged, window, state,
                               env_sps=(state["frames"] - frames_log) / max(now - t_log, 1e-9),
                               ups=(state["updates"] - updates_log) / max(now - t_log, 1e-9))
            if lr_decay.steps > 0:
                metrics["train/lr_factor"] = lr_decay.factor(state["frames"])
            if fall and falls.curriculum_steps > 0:
                metrics["train/fall_strength_share"] = falls.strength_share
            if firmware_from > 0:
                metrics["train/firmware_on"] = float(state["frames"] >= firmware_from)
            logger.log(metrics, step=state["frames"])
            progress.write(_one_line(metrics, state))
            sums, n_logged, last_log = {}, 0, state["frames"]
            t_log, frames_log, updates_log = now, state["frames"], state["updates"]
        if at_boundary and (due_val or done) and validator is not None:
            state["elapsed_s"] = time.perf_counter() - t_start
            held = state["frames"] < warmup.steps  # the actor has not moved yet: scored, never selected
            bare = state["frames"] < firmware_from  # scored on the bare motors, not the env it ships in: never selected
            validator.env_cfg = bare_env if bare else cfg.env
            t_val = time.perf_counter()
            row = _validate(validator, average.module, device, state, window, cfg, selectable=not (held or bare))
            validation_wall_s = max(validation_wall_s, time.perf_counter() - t_val)  # the slowest so far: they vary with load
            logger.log({f"validation/{k}": v for k, v in row.items()}, step=state["frames"])
            progress.write(f"validation at {state['frames']} steps: head-hit rate {row['validation_head_hit_rate']:.2f} on "
                           f"{len(validator.falls)} validation falls; test cases {row['test_head_hits']}/{len(validator.cases)}"
                           f"{' (best so far)' if row['best'] else ''}"
                           f"{' (actor held: not selectable)' if held else ''}"
                           f"{' (bare motors, before train.firmware_from_steps: not selectable)' if bare else ''}")
            last_val = state["frames"]
        if at_boundary and (due_ckpt or done):
            state["elapsed_s"] = time.perf_counter() - t_start
            state["window"] = {k: list(v) for k, v in window.items()}
            t_ckpt = time.perf_counter()
            ckpt.save_atomic(_snapshot(loss, optimizer, buffer, env, state, average), last)
            checkpoint_wall_s = time.perf_counter() - t_ckpt
            last_ckpt = state["frames"]
        if at_boundary:
            t_boundary = time.perf_counter()  # the next episode's wall-clock starts after this boundary's validation and checkpoint
        if done:
            break
    progress.close()
    if collector is not None:
        collector.shutdown()
    state["elapsed_s"] = time.perf_counter() - t_start
    shipped = average.module  # the actor, or its Polyak average (agent.policy_average_tau)
    save_policy(run_dir / "last_policy.pt", shipped, input_scale, cfg)
    if state["best_actor"] is not None:  # ship the validation-selected policy (Score.better_than)
        shipped.load_state_dict(state["best_actor"])
    save_policy(run_dir / "policy.pt", shipped, input_scale, cfg)
    if state["curve"]:
        write_json_atomic(run_dir / "curve.json", {"curve": state["curve"], "selected": state["best"]})
        save_figure(learning_curve_figure([(f"{cfg.direction.name} seed {cfg.seed}", state["curve"])]),
                    run_dir / "figures" / "learning_curve.png")

    results: dict[str, Any] = {"train": {"steps": state["frames"], "updates": state["updates"],
                                         "episodes": state["episodes"], "wall_clock_s": state["elapsed_s"],
                                         "selected": state["best"], "demos": demo_info}}
    if fall and cfg.train.evaluate_at_end:
        evaluation = evaluate(cfg, policy_controller(shipped, device, cfg.env, bool(cfg.train.get("mirror_average", False))))
        evaluation["train"] = results["train"]
        write_json_atomic(run_dir / "results.json", evaluation)
        print(format_table(evaluation))
        figures = evaluation_figures(evaluation, run_dir / "figures")
        logger.log_evaluation(evaluation, step=state["frames"], figures=figures)
        results = evaluation
    else:
        recent = list(window["return"])[-10:]
        results["recent_return"] = float(np.mean(recent)) if recent else None
        if not fall:
            results["eval_return"] = evaluate_gym(env, shipped, int(cfg.train.eval_episodes), device)
            print(f"mean return of the policy's mean action over {cfg.train.eval_episodes} episodes: "
                  f"{results['eval_return']:.1f} (last 10 training episodes: {results['recent_return']:.1f})")
            logger.log({"eval/return": results["eval_return"]}, step=state["frames"])
        write_json_atomic(run_dir / "results.json", results)
    logger.finish()
    env.close()
    return results


def stop_for_time(elapsed_s: float, limit_s: float, *reserve_s: float) -> bool:
    """``train.time_limit_min``: stop now, so that what a run does after its last step ends by the
    limit too. Issue 17 counts a controller's whole training wall-clock against its 60 minutes; a
    run that only stopped collecting at the limit overran it by 25-30 s: the wait for the next
    episode boundary, the closing validation and the closing checkpoint. ``reserve_s`` are those,
    as measured: the latest episode and checkpoint, the slowest validation (0 until measured)."""
    return elapsed_s + sum(reserve_s) >= limit_s


@torch.no_grad()
def evaluate_gym(env, actor, episodes: int, device) -> float:
    """Mean return of the policy's mean action over full episodes of a Gymnasium task."""
    controller = policy_controller(actor, device)
    returns = []
    for _ in range(episodes):
        rollout = env.rollout(100_000, controller.policy, break_when_any_done=True)
        returns.append(float(rollout["next", "reward"].sum()))
    return float(np.mean(returns))


LOSSES = ("loss_actor", "loss_qvalue", "loss_value", "loss_alpha")
LOGGED = (*LOSSES, "alpha", "entropy", "loss_smoothness")


def make_update(loss, optimizer, target_update, compile: bool = False, order: str = "joint"):
    """One SAC update per call, then the Polyak update of the targets (tau, Table 1).

    ``order`` (``agent.update_order``):

    * ``joint``: the four losses of Eq. 3.2-3.9 in one backward pass (their parameter sets are
      disjoint: each loss detaches the networks it only reads) and one Adam step; the actor's loss
      reads the critics as they were before this update's step.
    * ``sequential``: the critics' losses, their step, then the actor's and alpha's losses on the
      stepped critics and a second step (Haarnoja et al. 2018b's Algorithm 1, CleanRL's order;
      the same forward passes, except the fused v1 loss's extra policy sample for V). Adam
      skips the parameters without a gradient, so each step moves only its own networks.

    With ``compile`` the losses and their backward go through ``torch.compile`` (as TorchRL's
    sota SAC does); the optimiser stays eager (fused Adam)."""
    if order not in UPDATE_ORDERS:
        raise ValueError(f"unknown agent.update_order={order!r}; valid choices: {list(UPDATE_ORDERS)}")
    if hasattr(loss, "write_gradients"):  # agent.loss=manual: the gradients without autograd
        if order != "joint" or compile:
            raise ValueError("agent.loss=manual writes the joint update's gradients by hand: it takes neither "
                             "agent.update_order=sequential nor agent.compile=true (use agent.loss=fused)")

        def manual_update(batch: TensorDictBase) -> dict[str, float]:
            out = loss.write_gradients(batch)
            optimizer.step()
            target_update.step()
            return {k: float(out[k]) for k in LOGGED}
        return manual_update
    phases = [loss] if order == "joint" else list(loss_phases(loss))

    def backward(part):
        def forward_backward(batch: TensorDictBase) -> TensorDictBase:
            out = part(batch)
            sum(out[k] for k in LOSSES if k in out.keys()).backward()  # v2 has no loss_value
            return out.select(*LOGGED, strict=False).detach()
        return torch.compile(forward_backward) if compile else forward_backward

    steps = [backward(part) for part in phases]

    def update(batch: TensorDictBase) -> dict[str, float]:
        logged: dict[str, float] = {}
        for step in steps:
            optimizer.zero_grad(set_to_none=True)
            out = step(batch)
            optimizer.step()
            logged.update({k: float(out[k]) for k in LOGGED if k in out.keys()})
        target_update.step()
        return logged

    return update


def _validate(validator: Validator, actor, device, state: dict, window: dict[str, deque], cfg: Any,
              selectable: bool = True) -> dict[str, Any]:
    """Score the mean action (mirror-averaged with ``train.mirror_average``), append the
    learning-curve row, keep the actor if it is the best. A row scored while
    ``train.actor_warmup_steps`` holds the actor (``selectable`` false) is in the curve but is never
    selected: it scores the loaded or initial actor, not what this run learned, and a fine-tune under
    a new reward would otherwise ship the controller it started from whenever its head-hit rate
    does not beat it."""
    score = validator(policy_controller(actor, device, cfg.env, bool(cfg.train.get("mirror_average", False))))
    best = state["best"]
    is_best = selectable and score.better_than(
        None if best is None else Score(best["validation_head_hit_rate"], best["validation_head_velocity_mps"], 0, 0))
    row = {"env_steps": state["frames"], "updates": state["updates"], "wall_clock_s": round(state["elapsed_s"], 1),
           "validation_head_hit_rate": score.head_hit_rate, "validation_head_velocity_mps": score.head_velocity_mps,
           "test_head_hits": score.test_head_hits, "test_cases": score.test_cases,
           "train_head_hit_rate": float(np.mean(window["head_hit"])) if window["head_hit"] else None,
           "best": is_best}
    state["curve"].append(row)
    if is_best:
        state["best"] = {k: v for k, v in row.items() if k != "best"}
        state["best_actor"] = {k: v.detach().cpu().clone() for k, v in actor.state_dict().items()}
    return row


def _episode_stats(data: TensorDictBase, fall: bool, window: dict[str, deque], state: dict) -> None:
    done = data["next", "done"].squeeze(-1)
    if not done.any():
        return
    ended = data["next"][done]
    state["episodes"] += int(done.sum())
    ret = ended.get("episode_reward").reshape(-1)
    window["return"].extend(ret.tolist())
    state.setdefault("interval_returns", []).extend(ret.tolist())
    if fall:
        window["head_hit"].extend(ended["impacts", "hit"][:, 0].float().tolist())
        v = ended["impacts", "impact_velocity"][:, 0]
        window["head_velocity"].extend(v[ended["impacts", "hit"][:, 0]].tolist())
        for t in TERMS:
            state.setdefault("last_terms", {})[t] = float(ended["episode_terms", t].mean())


def _summary(sums, n, window, state, env_sps: float, ups: float) -> dict[str, float]:
    m = {f"train/{k}": v / n for k, v in sums.items()} if n else {}
    m.update({"train/env_steps": state["frames"], "train/updates": state["updates"], "train/episodes": state["episodes"],
              "speed/env_steps_per_s": env_sps, "speed/updates_per_s": ups})
    if window["return"]:
        m["episode/return"] = float(np.mean(window["return"]))
    if state.get("interval_returns"):
        m["episode/return_interval"] = float(np.mean(state["interval_returns"]))
        state["interval_returns"] = []
    if window["head_hit"]:
        m["episode/head_hit_rate"] = float(np.mean(window["head_hit"]))
    if window["head_velocity"]:
        m["episode/max_head_impact_velocity_mps"] = float(np.max(window["head_velocity"]))
    for t, v in state.get("last_terms", {}).items():
        m[f"episode/reward_{t}"] = v
    return m


def _one_line(m: dict[str, float], state: dict) -> str:
    parts = [f"step {state['frames']:>8d}", f"episodes {state['episodes']:>5d}"]
    for key, label, fmt in (("episode/return_interval", "return", "{:8.2f}"), ("episode/head_hit_rate", "head-hit", "{:5.2f}"),
                            ("train/alpha", "alpha", "{:.4f}"), ("train/loss_qvalue", "q-loss", "{:.4f}"),
                            ("speed/env_steps_per_s", "env/s", "{:6.0f}"), ("speed/updates_per_s", "upd/s", "{:5.1f}")):
        if key in m:
            parts.append(f"{label} {fmt.format(m[key])}")
    return " | ".join(parts)


# ---- checkpoints ---------------------------------------------------------------------------
def _snapshot(loss, optimizer, buffer, env, state, average: PolicyAverage) -> dict[str, Any]:
    return {"version": 1, "state": {k: v for k, v in state.items()}, "loss": loss.state_dict(),
            "policy_average": average.state_dict(),
            "optimizer": optimizer.state_dict(), "replay_buffer": buffer_state(buffer),
            "rng": {"torch": torch.get_rng_state(), "python": list(random.getstate()[1]),
                    "python_version": random.getstate()[0], "python_gauss": random.getstate()[2],
                    "env": _env_rng_state(env)}}


def _env_rng_state(env) -> Any:
    base = getattr(env, "base_env", env)
    rng = getattr(base, "rng", None)
    return rng.bit_generator.state if isinstance(rng, np.random.Generator) else None


#: What a resumed run may change: how long it goes on and how it reports. Everything else in
#: these sections is fixed by the checkpoint (the optimiser's learning rates, the loss's gamma,
#: the buffer, the RNG streams), so an override there would silently do nothing.
RESUME_FIXED_SECTIONS = ("agent", "env", "direction", "train", "seed")
RESUME_MAY_CHANGE = ("train.steps", "train.time_limit_min", "train.progress", "train.log_every_steps",
                     "train.checkpoint_every_steps", "train.evaluate_at_end", "train.eval_episodes",
                     "train.probe_cache_dir")


def check_resume_config(saved_path: Path, cfg: Any) -> None:
    """Refuse to resume with a learner, task or seed other than the run's own (its ``config.yaml``):
    the checkpoint would override them without a word. Keys the saved file lacks (added since) pass."""
    if not saved_path.is_file():
        return
    saved = _flat_config(OmegaConf.to_container(OmegaConf.load(saved_path), resolve=True))
    given = _flat_config(OmegaConf.to_container(cfg, resolve=True))
    changed = sorted(k for k in given.keys() & saved.keys()
                     if k.split(".")[0] in RESUME_FIXED_SECTIONS and k not in RESUME_MAY_CHANGE
                     and given[k] != saved[k])
    if changed:
        listed = ", ".join(f"{k}={given[k]!r} (the run's: {saved[k]!r})" for k in changed[:6])
        raise ckpt.CheckpointError(
            f"resume=true continues {saved_path.parent} as it was trained, but this command changes {listed}"
            f"{' and more' if len(changed) > 6 else ''}. Resume with the run's values, or train a new run in "
            f"another hydra.run.dir. Of {', '.join(RESUME_FIXED_SECTIONS)}, a resumed run may change only "
            f"{', '.join(RESUME_MAY_CHANGE)}")


def _flat_config(tree: Any, prefix: str = "") -> dict[str, Any]:
    if not isinstance(tree, dict):
        return {prefix: tree}
    out: dict[str, Any] = {}
    for key, value in tree.items():
        out.update(_flat_config(value, f"{prefix}.{key}" if prefix else str(key)))
    return out


def _restore(saved: dict, loss, optimizer, buffer, env, state: dict) -> None:
    if saved.get("version") != 1:
        raise ckpt.CheckpointError(f"unsupported checkpoint version {saved.get('version')!r}")
    loss.load_state_dict(saved["loss"])
    optimizer.load_state_dict(saved["optimizer"])
    load_buffer_state(buffer, saved["replay_buffer"])
    state.update(saved["state"])
    rng = saved["rng"]
    torch.set_rng_state(rng["torch"])
    random.setstate((rng["python_version"], tuple(rng["python"]), rng["python_gauss"]))
    base = getattr(env, "base_env", env)
    if rng.get("env") is not None and isinstance(getattr(base, "rng", None), np.random.Generator):
        base.rng.bit_generator.state = rng["env"]


def start_from(source: str | Path, loss, optimizer, average: PolicyAverage) -> None:
    """``train.init_from``: a new run that starts from another run's learner (not in the thesis).

    The networks, their target copies, the temperature and the policy average are taken as they
    were; Adam's moment estimates too, so the first updates are not the full-size steps of a fresh
    Adam, but each parameter group keeps the learning rate this run's config names. Nothing else
    carries over: the replay buffer, the step and update counts, the rng and the validation record
    belong to the run that was, so this run's curve and selection are its own.
    """
    path = ckpt.training_checkpoint(source)
    saved = ckpt.load(path)
    if saved.get("version") != 1 or "loss" not in saved:
        raise ckpt.CheckpointError(f"train.init_from={source}: {path} is not a training checkpoint "
                                   "(checkpoints/last.pt of a run); a shipped policy.pt holds the actor alone")
    lrs = [group["lr"] for group in optimizer.param_groups]
    try:
        loss.load_state_dict(saved["loss"])
        average.load_state_dict(saved.get("policy_average"))
        optimizer.load_state_dict(saved["optimizer"])
    except (RuntimeError, ValueError, KeyError) as e:
        raise ckpt.CheckpointError(
            f"train.init_from={source}: its learner does not fit this run's (agent.loss, agent.hidden_units, "
            f"agent.hidden_layers, agent.version, agent.policy_average_tau and the observation must match the run it "
            f"came from): {str(e).splitlines()[0][:200]}") from None
    for group, lr in zip(optimizer.param_groups, lrs):
        group["lr"] = lr


def start_actor_from(source: str | Path, actor, average: PolicyAverage) -> None:
    """``train.init_actor_from``: the actor (and the policy average, which starts equal to it) of a
    shipped controller, ``policy.pt`` alone; everything else is this run's fresh learner (not in the
    thesis). The controller's architecture must be this run's; its env is not checked beyond the
    observation and action sizes, so train it on the env it was trained in (its config.yaml)."""
    file = ckpt.policy_file(source)
    saved = ckpt.load(file)
    if not isinstance(saved, dict) or "actor" not in saved:
        raise ckpt.CheckpointError(f"train.init_actor_from={source}: {file} is not a shipped policy (policy.pt "
                                   "holds the actor's state dict under 'actor')")
    try:
        actor.load_state_dict(saved["actor"])
    except (RuntimeError, KeyError) as e:
        raise ckpt.CheckpointError(
            f"train.init_actor_from={source}: its actor does not fit this run's ({saved.get('hidden_layers')} x "
            f"{saved.get('hidden_units')} there; agent.hidden_layers, agent.hidden_units, agent.normalise_inputs and "
            f"the observation must match): {str(e).splitlines()[0][:200]}") from None
    average.module.load_state_dict(actor.state_dict())


def save_policy(path: Path, actor, input_scale: torch.Tensor, cfg: Any) -> None:
    """A shipped controller: the actor's state dict and what rebuilding it needs (config.yaml beside it)."""
    ckpt.save_atomic({"actor": {k: v.cpu() for k, v in actor.state_dict().items()}, "input_scale": input_scale.cpu(),
                      "hidden_units": int(cfg.agent.hidden_units), "hidden_layers": int(cfg.agent.hidden_layers),
                      "normalise_inputs": bool(cfg.agent.get("normalise_inputs", False))}, path)

