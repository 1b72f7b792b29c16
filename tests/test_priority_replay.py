"""Prioritised replay (agent.priority_alpha, Schaul et al. 2016): who is drawn, how they are weighted,
what the losses write back, and that a prioritised run checkpoints and resumes."""

import io

import pytest
import torch
from tensordict import TensorDict

from safefall.learning.replay import (PriorityReplay, buffer_state, is_prioritised, load_buffer_state,
                                     make_replay_buffer, sample_prioritised, update_priorities)


def _buffer(n=10, capacity=1000, batch=20000, alpha=1.0, beta=1.0):
    rb = make_replay_buffer(capacity, batch, priority_alpha=alpha, priority_beta=beta)
    rb.extend(TensorDict({"x": torch.arange(float(n))}, [n]))
    return rb


def test_uniform_replay_is_the_default():
    assert not is_prioritised(make_replay_buffer(100, 8)) and is_prioritised(_buffer())


def test_transitions_are_drawn_in_proportion_to_their_priority_to_the_alpha():
    torch.manual_seed(0)
    rb = _buffer(alpha=0.5)
    rb.update_priority(torch.arange(10), torch.tensor([1.0] * 9 + [81.0]))  # q = 1 ... 1, 9
    _, index = sample_prioritised(rb)
    assert (index == 9).float().mean().item() == pytest.approx(9 / 18, abs=0.015)
    assert set(index.tolist()) == set(range(10))  # the low-priority ones are still replayed


def test_importance_weights_undo_the_prioritisation_over_the_minibatchs_largest():
    torch.manual_seed(0)
    rb = _buffer(alpha=1.0, beta=1.0)
    rb.update_priority(torch.arange(10), torch.tensor([1.0] * 9 + [91.0]))
    batch, index = sample_prioritised(rb)
    weight = batch["priority_weight"]
    assert weight[index != 9].unique().tolist() == [1.0]
    assert weight[index == 9].unique().item() == pytest.approx(1 / 91, rel=1e-4)  # (N P)^-1, over the largest


def test_a_new_transition_is_written_at_the_highest_priority_seen():
    rb = _buffer(n=4, alpha=1.0)
    rb.update_priority(torch.arange(4), torch.tensor([0.0, 0.0, 0.0, 7.0]))
    rb.extend(TensorDict({"x": torch.tensor([9.0])}, [1]))
    assert rb.sampler._q.view(-1)[4].item() == pytest.approx(7.0 + 1e-6)


def test_the_losses_td_error_becomes_the_new_priority():
    rb = _buffer(n=4, batch=4, alpha=1.0)
    batch, index = sample_prioritised(rb)
    batch.set("td_error", torch.tensor([0.5, 2.0, 0.5, 2.0]))
    update_priorities(rb, index, batch)
    assert rb.sampler._q.view(-1)[index[1]].item() == pytest.approx(2.0 + 1e-6)


def test_a_non_finite_td_error_is_a_clear_error():
    rb = _buffer(n=4, alpha=1.0)
    with pytest.raises(ValueError, match="non-finite TD error"):
        rb.update_priority(torch.arange(2), torch.tensor([1.0, float("nan")]))


def test_priorities_survive_a_weights_only_checkpoint_round_trip():
    rb = _buffer(n=300, capacity=1000, batch=8, alpha=0.6)
    rb.update_priority(torch.arange(300), torch.rand(300) * 5)
    buf = io.BytesIO()
    torch.save(buffer_state(rb), buf)
    buf.seek(0)
    restored = make_replay_buffer(1000, 8, priority_alpha=0.6)
    load_buffer_state(restored, torch.load(buf, weights_only=True))
    assert torch.equal(restored.sampler._q, rb.sampler._q) and torch.equal(restored.sampler._sums, rb.sampler._sums)
    assert restored.sampler.default_priority == rb.sampler.default_priority and len(restored) == 300


def test_resuming_with_another_alpha_is_refused_by_name():
    state = PriorityReplay(100, 0.6, 0.4).state_dict()
    with pytest.raises(ValueError, match="agent.priority_alpha"):
        PriorityReplay(100, 0.7, 0.4).load_state_dict(state)


@pytest.mark.parametrize("alpha, beta", [(1.5, 0.4), (0.6, -0.1)])
def test_alpha_and_beta_outside_zero_to_one_are_refused(make_cfg, alpha, beta):
    from safefall.config import ConfigError, validate
    with pytest.raises(ConfigError, match="priority_alpha"):
        validate(make_cfg(f"agent.priority_alpha={alpha}", f"agent.priority_beta={beta}"))


def test_demonstrations_and_prioritised_replay_together_are_refused(make_cfg, tmp_path):
    from safefall.config import ConfigError, validate
    demos = tmp_path / "demos.json"
    demos.write_text("{}")
    with pytest.raises(ConfigError, match="one or the other"):
        validate(make_cfg(f"train.demos={demos}", "agent.priority_alpha=0.6"))
