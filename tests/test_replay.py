"""The Eq. 4.1 reward rewriting writer, against rewards computed by hand."""

import io

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from tensordict import TensorDict

from safefall.learning.replay import (STEPS_KEY, RewardRewritingWriter, buffer_state, load_buffer_state,
                                     make_replay_buffer, n_step_transitions, rewrite_rewards)


def transitions(tid, future, immediate=None, done_last=True, start=0):
    n = len(future)
    immediate = immediate if immediate is not None else [0.0] * n
    done = torch.zeros(n, 1, dtype=torch.bool)
    if done_last:
        done[-1] = True
    return TensorDict({
        ("collector", "traj_ids"): torch.full((n,), tid),
        "step": torch.arange(start, start + n),
        ("next", "reward_future"): torch.tensor(future, dtype=torch.float32).unsqueeze(-1),
        ("next", "reward_immediate"): torch.tensor(immediate, dtype=torch.float32).unsqueeze(-1),
        ("next", "reward"): torch.zeros(n, 1),
        ("next", "done"): done,
    }, [n])


def test_rewrite_matches_a_hand_computation():
    # lambda = 0.5, T = 2: weights 1, 0.5, 0.25 (sum 1.75)
    f = torch.tensor([1.0, 0.0, 0.0, 0.0, 4.0])
    imm = torch.tensor([-0.1, -0.1, 0.0, 0.0, 0.0])
    expected = torch.tensor([-0.1 + 1 / 1.75, -0.1, 0.25 * 4 / 1.75, 0.5 * 4 / 1.75, 4 / 1.75])
    torch.testing.assert_close(rewrite_rewards(f, imm, 0.5, 2), expected)


def test_horizon_zero_returns_the_plain_reward():
    f, imm = torch.randn(7), torch.randn(7)
    torch.testing.assert_close(rewrite_rewards(f, imm, 0.98, 0), f + imm)


def test_constant_future_reward_keeps_its_scale_away_from_the_end():
    r = rewrite_rewards(torch.full((50,), -2.0), torch.zeros(50), 0.98, 20)
    torch.testing.assert_close(r[:29], torch.full((29,), -2.0))
    assert (r[30:] > -2.0).all()  # past the end of the episode the future counts as zero


def test_writer_holds_an_episode_until_it_ends():
    rb = make_replay_buffer(100, 2, RewardRewritingWriter(0.5, 2))
    rb.extend(transitions(0, [1.0, 0.0], done_last=False))
    assert len(rb) == 0 and rb.writer.pending_transitions == 2
    rb.extend(transitions(0, [0.0, 0.0, 4.0], start=2))
    assert len(rb) == 5 and rb.writer.pending_transitions == 0
    stored = rb[:]
    torch.testing.assert_close(stored["step"], torch.arange(5))
    torch.testing.assert_close(stored["next", "reward"].squeeze(-1),
                               rewrite_rewards(torch.tensor([1.0, 0, 0, 0, 4]), torch.zeros(5), 0.5, 2))


def test_time_limit_cut_episode_is_rewritten_with_zero_future_past_the_cut():
    rb = make_replay_buffer(100, 2, RewardRewritingWriter(0.98, 20))
    rb.extend(transitions(3, [0.0] * 9 + [-5.0]))  # truncated: the last step's impact has no future
    r = rb[:]["next", "reward"].squeeze(-1)
    weights = 0.98 ** torch.arange(21)
    assert r[-1].item() == pytest.approx(-5.0 / weights.sum().item(), rel=1e-5)
    assert r[0].item() == pytest.approx(-5.0 * 0.98 ** 9 / weights.sum().item(), rel=1e-5)


def test_writer_state_survives_a_checkpoint_round_trip():
    rb = make_replay_buffer(100, 2, RewardRewritingWriter(0.5, 2))
    rb.extend(transitions(0, [1.0, 2.0, 3.0]))
    rb.extend(transitions(1, [1.0, 0.0], done_last=False))
    buf = io.BytesIO()
    torch.save(rb.state_dict(), buf)
    buf.seek(0)
    restored = make_replay_buffer(100, 2, RewardRewritingWriter(0.5, 2))
    restored.load_state_dict(torch.load(buf, weights_only=True))
    assert len(restored) == 3 and restored.writer.pending_transitions == 2
    restored.extend(transitions(1, [7.0], start=2))
    assert len(restored) == 6
    expected = rewrite_rewards(torch.tensor([1.0, 0.0, 7.0]), torch.zeros(3), 0.5, 2)
    torch.testing.assert_close(restored[3:6]["next", "reward"].squeeze(-1), expected)


def _saved(state) -> tuple[int, dict]:
    buf = io.BytesIO()
    torch.save(state, buf)
    size = buf.tell()
    buf.seek(0)
    return size, torch.load(buf, weights_only=True)


@pytest.mark.parametrize("written", [30, 1030])  # part-filled, and wrapped round
def test_a_checkpointed_buffer_holds_only_its_transitions_and_resumes_as_it_was(written):
    rb = make_replay_buffer(1000, 2)
    rb.extend(transitions(0, [float(i) for i in range(written)]))
    size, state = _saved(buffer_state(rb))
    full_size, _ = _saved(rb.state_dict())
    assert size < full_size / 4 if written < 1000 else size <= full_size * 1.01
    restored = make_replay_buffer(1000, 2)
    load_buffer_state(restored, state)
    for b in (rb, restored):
        b.extend(transitions(1, [-1.0, -2.0]))
    held = len(rb)
    assert len(restored) == held == min(written + 2, 1000)
    assert (restored[:held] == rb[:held]).all()


def test_a_full_buffer_state_from_an_older_checkpoint_still_loads():
    rb = make_replay_buffer(100, 2)
    rb.extend(transitions(0, [1.0, 2.0, 3.0]))
    restored = make_replay_buffer(100, 2)
    load_buffer_state(restored, _saved(rb.state_dict())[1])
    assert len(restored) == 3 and (restored[:3] == rb[:3]).all()


def test_done_before_the_end_of_a_trajectory_is_an_error():
    td = transitions(0, [1.0, 2.0, 3.0])
    td["next", "done"][0] = True
    with pytest.raises(ValueError, match="done flag before its last transition"):
        make_replay_buffer(10, 2, RewardRewritingWriter()).extend(td)


@st.composite
def interleaved_batches(draw):
    """Several episodes, their transitions interleaved in random order across random batch cuts,
    each episode's own order preserved (as a collector delivers them)."""
    n_eps = draw(st.integers(1, 5))
    episodes = [draw(st.lists(st.floats(-10, 10, allow_nan=False, width=32), min_size=1, max_size=30))
                for _ in range(n_eps)]
    order = [e for e, ep in enumerate(episodes) for _ in ep]
    order = draw(st.permutations(order))
    cuts = sorted(draw(st.lists(st.integers(1, max(1, len(order) - 1)), max_size=4, unique=True)))
    return episodes, list(order), cuts


@settings(max_examples=60, deadline=None)
@given(interleaved_batches(), st.floats(0.0, 1.0), st.integers(0, 25))
def test_interleaved_and_split_episodes_are_rewritten_as_if_alone(case, lam, horizon):
    episodes, order, cuts = case
    position = [0] * len(episodes)
    rows = []
    for e in order:
        k = position[e]
        position[e] += 1
        rows.append(transitions(e, [episodes[e][k]], done_last=k == len(episodes[e]) - 1, start=k))
    stream = torch.cat(rows, 0)
    rb = make_replay_buffer(1000, 2, RewardRewritingWriter(lam, horizon))
    for chunk in torch.tensor_split(torch.arange(len(stream)), cuts):
        rb.extend(stream[chunk])
    assert len(rb) == sum(map(len, episodes)) and rb.writer.pending_transitions == 0
    stored = rb[:]
    for e, ep in enumerate(episodes):
        mine = stored[stored["collector", "traj_ids"] == e]
        torch.testing.assert_close(mine["step"], torch.arange(len(ep)))
        expected = rewrite_rewards(torch.tensor(ep), torch.zeros(len(ep)), lam, horizon)
        torch.testing.assert_close(mine["next", "reward"].squeeze(-1), expected, rtol=1e-5, atol=1e-5)


def test_bad_buffer_and_writer_settings_are_rejected():
    with pytest.raises(ValueError, match="replay buffer size must be positive, got -5"):
        make_replay_buffer(-5, 2)
    with pytest.raises(ValueError, match="lambda"):
        RewardRewritingWriter(lam=1.5)
    with pytest.raises(ValueError, match="horizon"):
        RewardRewritingWriter(horizon=-1)


def _episode(rewards, terminated_last=True):
    n = len(rewards)
    end = torch.zeros(n, 1, dtype=torch.bool)
    end[-1] = True
    return TensorDict({
        ("collector", "traj_ids"): torch.zeros(n, dtype=torch.long),
        "observation": torch.arange(n, dtype=torch.float32).unsqueeze(-1),
        ("next", "observation"): torch.arange(1, n + 1, dtype=torch.float32).unsqueeze(-1),
        ("next", "reward"): torch.tensor(rewards, dtype=torch.float32).unsqueeze(-1),
        ("next", "done"): end.clone(),
        ("next", "terminated"): end.clone() if terminated_last else torch.zeros(n, 1, dtype=torch.bool),
    }, [n])


def test_n_step_transitions_match_a_hand_computation():
    # gamma 0.5, n 3: r_t + 0.5 r_t+1 + 0.25 r_t+2, stopping at the episode's last step
    out = n_step_transitions(_episode([1.0, 2.0, 3.0, 4.0]), 3, 0.5)
    torch.testing.assert_close(out["next", "reward"].squeeze(-1), torch.tensor([2.75, 4.5, 5.0, 4.0]))
    torch.testing.assert_close(out["next", "observation"].squeeze(-1), torch.tensor([3.0, 4.0, 4.0, 4.0]))
    torch.testing.assert_close(out[STEPS_KEY].squeeze(-1), torch.tensor([3.0, 3.0, 2.0, 1.0]))
    assert out["next", "terminated"].squeeze(-1).tolist() == [False, True, True, True]
    torch.testing.assert_close(out["observation"], _episode([0.0] * 4)["observation"])  # the states stay


def test_a_truncated_episode_keeps_bootstrapping_from_its_last_state():
    out = n_step_transitions(_episode([1.0, 1.0, 1.0], terminated_last=False), 2, 0.9)
    assert not out["next", "terminated"].any()
    assert out["next", "done"].squeeze(-1).tolist() == [False, True, True]
    torch.testing.assert_close(out[STEPS_KEY].squeeze(-1), torch.tensor([2.0, 2.0, 1.0]))


def test_one_step_leaves_the_episode_unchanged():
    episode = _episode([1.0, 2.0])
    assert n_step_transitions(episode, 1, 0.99) is episode


def test_the_writer_makes_n_step_transitions_of_the_rewritten_rewards():
    lam, horizon, gamma = 0.5, 2, 0.9
    future, immediate = [1.0, 0.0, 0.0, 0.0, 4.0], [-0.1, -0.1, 0.0, 0.0, 0.0]
    rb = make_replay_buffer(100, 2, RewardRewritingWriter(lam, horizon, n_step=3, gamma=gamma))
    rb.extend(transitions(0, future, immediate))
    rewritten = rewrite_rewards(torch.tensor(future), torch.tensor(immediate), lam, horizon)
    expected = torch.stack([sum(gamma ** k * rewritten[t + k] for k in range(min(3, 5 - t))) for t in range(5)])
    torch.testing.assert_close(rb[:]["next", "reward"].squeeze(-1), expected)
    torch.testing.assert_close(rb[:][STEPS_KEY].squeeze(-1), torch.tensor([3.0, 3.0, 3.0, 2.0, 1.0]))


def test_the_writer_without_rewriting_only_makes_n_step_transitions():
    rb = make_replay_buffer(100, 2, RewardRewritingWriter(n_step=2, gamma=0.5, rewrite=False))
    rb.extend(_episode([1.0, 2.0, 3.0]))
    torch.testing.assert_close(rb[:]["next", "reward"].squeeze(-1), torch.tensor([2.0, 3.5, 3.0]))


def test_n_step_below_one_is_rejected():
    with pytest.raises(ValueError, match="n_step"):
        RewardRewritingWriter(n_step=0)
