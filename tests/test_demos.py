"""Oracle demonstrations (train.demos): what is replayed, what is kept, how minibatches mix them."""

import json
from dataclasses import replace

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from safefall.config import ConfigError, validate
from safefall.learning.demos import DemoError, MixedSampler, demo_split, load_demos, replay_demos
from safefall.learning.replay import make_replay_buffer, rewrite_rewards
from safefall.learning.train import EPISODE_KEYS, REWRITE_KEYS, STORED_KEYS, train
from safefall.reporting.oracle import knot_commands, rollout_costs
from safefall.reporting.validation import validation_falls
from safefall.simulation.falls import FixedFalls

from test_train import small

KEEP = STORED_KEYS + EPISODE_KEYS + REWRITE_KEYS


def write_demos(path, falls, knots, direction="forward", saved=None):
    entries = [{"fall": f.to_dict(), "saved": ok, "best_safe_return": -1.0 if ok else None,
                "safe_knots": np.asarray(k).tolist() if ok else None}
               for f, k, ok in zip(falls, knots, [True] * len(falls) if saved is None else saved)]
    path.write_text(json.dumps({"direction": direction, "falls": entries}))
    return path


def test_a_replayed_demonstration_keeps_exactly_the_falls_its_commands_keep_head_safe(make_cfg):
    """The replay in the training env agrees fall by fall with the oracle's own rollout of the same
    command sequences (jitter-free falls, so both envs start from the same state)."""
    cfg = make_cfg("direction=forward")
    falls = [replace(f, jitter=0.0) for f in validation_falls("forward", cfg.env.falls, 6, seed=5)]
    knots = np.random.default_rng(0).normal(0.0, 0.6, (len(falls), 4, 8))
    from safefall.api import fall_env
    env = fall_env(cfg.env, FixedFalls(falls), num_envs=len(falls), control_hz=float(cfg.env.control_hz), seed=0)
    _, hits, _ = rollout_costs(env, knot_commands(knots, 200))
    env.close()
    assert hits.any() and not hits.all()  # both outcomes occur, so the check below can fail
    data, kept = replay_demos(cfg, falls, list(knots), KEEP, seed=1)
    assert kept == int((~hits).sum()) and data.batch_size.numel() == kept * 200
    expected = torch.as_tensor(knot_commands(knots[~hits], 200), dtype=torch.float32).reshape(-1, 8)
    assert torch.allclose(data["action"], expected)


def test_demonstrations_are_rewritten_by_eq_4_1_like_online_episodes(make_cfg, tmp_path, monkeypatch):
    import safefall.learning.train as train_module
    built = {}
    make = train_module.demo_buffer

    def keep(*args, **kwargs):
        built["demos"] = make(*args, **kwargs)
        return built["demos"]

    monkeypatch.setattr(train_module, "demo_buffer", keep)
    falls = validation_falls("forward", make_cfg("direction=forward").env.falls, 2, 3)
    demos = write_demos(tmp_path / "demos.json", falls, np.zeros((2, 3, 8)))
    run = tmp_path / "run"
    run.mkdir()
    results = train(make_cfg(*small(tmp_path, f"train.demos={demos}", "train.steps=150", "train.evaluate_at_end=false",
                                    "train.validate_every_steps=0")), run)
    buffer, kept, offered = built["demos"]
    assert (kept, offered, len(buffer)) == (2, 2, 60)  # two 30-step falls (env.episode_s=0.3), nothing falls that fast
    assert results["train"]["updates"] > 0
    data = buffer[:len(buffer)]
    for tid in data["collector", "traj_ids"].unique():
        ep = data[data["collector", "traj_ids"] == tid]
        expected = rewrite_rewards(ep["next", "reward_future"], ep["next", "reward_immediate"], 0.98, 20)
        assert torch.allclose(ep["next", "reward"], expected)
        assert not torch.allclose(ep["next", "reward"], ep["next", "reward_future"] + ep["next", "reward_immediate"])


@pytest.mark.parametrize("fraction, batch, split", [(0.5, 256, (128, 128)), (0.25, 10, (8, 2)), (0.01, 32, (31, 1))])
def test_a_demo_fraction_splits_every_minibatch(fraction, batch, split):
    assert demo_split(fraction, batch) == split


def test_a_mixed_minibatch_holds_its_share_of_demonstrations():
    online, demos = make_replay_buffer(100, 24), make_replay_buffer(100, 8)
    online.extend(TensorDict({"observation": torch.zeros(100, 3)}, [100]))
    demos.extend(TensorDict({"observation": torch.ones(100, 3)}, [100]))
    batch = MixedSampler(online, demos).sample()
    assert batch.batch_size.numel() == 32 and int(batch["observation"][:, 0].sum()) == 8


def test_demonstrations_of_another_direction_are_a_clear_error(make_cfg, tmp_path):
    falls = validation_falls("backward", make_cfg("direction=backward").env.falls, 1, 3)
    path = write_demos(tmp_path / "d.json", falls, np.zeros((1, 2, 8)), direction="backward")
    with pytest.raises(DemoError, match="direction 'backward'.*direction='forward'"):
        load_demos(path, "forward")


def test_a_demonstrations_file_with_no_head_safe_fall_is_a_clear_error(make_cfg, tmp_path):
    falls = validation_falls("forward", make_cfg("direction=forward").env.falls, 2, 3)
    path = write_demos(tmp_path / "d.json", falls, np.zeros((2, 2, 8)), saved=[False, False])
    with pytest.raises(DemoError, match="no head-safe demonstration in 2 falls"):
        load_demos(path, "forward")


def test_a_corrupt_demonstrations_file_is_a_clear_error(tmp_path):
    path = tmp_path / "d.json"
    path.write_text("{not json")
    with pytest.raises(DemoError, match="not valid JSON"):
        load_demos(path, "forward")


@pytest.mark.parametrize("override, message", [
    ("train.demo_fraction=1.0", "train.demo_fraction=1.0 must be in"),
    ("train.demos=/no/such/file.json", "train.demos=/no/such/file.json: file not found"),
])
def test_bad_demonstration_settings_name_the_key(make_cfg, tmp_path, override, message):
    falls = validation_falls("forward", make_cfg("direction=forward").env.falls, 1, 3)
    demos = write_demos(tmp_path / "d.json", falls, np.zeros((1, 2, 8)))
    with pytest.raises(ConfigError, match=message):
        validate(make_cfg("direction=forward", f"train.demos={demos}", override))


def test_demonstrations_with_a_gymnasium_task_are_rejected(make_cfg, tmp_path):
    path = tmp_path / "d.json"
    path.write_text("{}")
    with pytest.raises(ConfigError, match="env=fall only"):
        validate(make_cfg("env=gym", f"train.demos={path}"))
