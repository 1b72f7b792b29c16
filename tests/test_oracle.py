"""The per-fall oracle: CEM over open-loop motor commands, the reference for what any leg
controller could save (safefall.reporting.oracle)."""

from dataclasses import replace

import numpy as np
import pytest

from safefall.api import env_config
from safefall.reporting.oracle import HEAD_HIT_COST, knot_commands, main, save_fall
from safefall.simulation.falls import test_cases


def test_knots_are_interpolated_linearly_over_the_episode_and_clipped():
    knots = np.array([[[0.0, -2.0], [1.0, 0.0], [0.5, 2.0]]])  # 1 candidate, 3 knots, 2 motors
    c = knot_commands(knots, 5)
    assert c.shape == (1, 5, 2)
    np.testing.assert_allclose(c[0, :, 0], [0.0, 0.5, 1.0, 0.75, 0.5])
    np.testing.assert_allclose(c[0, :, 1], [-1.0, -1.0, 0.0, 1.0, 1.0])  # clipped to the motors' [-1, 1]


def test_a_fall_too_short_to_reach_the_floor_is_saved_at_once_with_zero_cost():
    cfg = env_config(episode_s=0.1)
    r = save_fall(cfg, test_cases("forward")[0], population=4, elites=2, iterations=3)
    assert r["saved"] and r["cost"] == 0.0 and r["iterations"] == 1


def test_a_fall_that_starts_lying_down_cannot_be_saved_and_costs_a_head_hit():
    cfg = env_config(episode_s=0.4)
    lying = replace(test_cases("forward")[0], name="lying", tilt_deg=88.0, velocity_mps=1.0)
    r = save_fall(cfg, lying, population=4, elites=2, iterations=2)
    assert not r["saved"] and r["cost"] >= HEAD_HIT_COST and r["iterations"] == 2
    assert r["cost"] <= r["freed_cost"]  # the freed command is a candidate: the search never does worse


def test_cli_refuses_an_empty_search(capsys):
    with pytest.raises(SystemExit):
        main(["forward", "--falls", "0"])
    assert "--falls must be at least 1" in capsys.readouterr().err


def test_the_reward_objective_never_returns_less_than_the_freed_command_and_runs_every_iteration():
    """--objective reward: CEM maximises the episode return, so its best is at least the freed
    (zero) command's, which is always a candidate; the search does not stop at a head-safe rollout."""
    cfg = env_config(episode_s=0.3)
    r = save_fall(cfg, test_cases("forward")[0], population=4, elites=2, iterations=2, objective="reward")
    assert r["iterations"] == 2 and r["return"] >= r["freed_return"]
    assert r["best_safe_return"] is not None and r["best_safe_return"] >= r["return"]  # too short to land: all safe


def test_an_unknown_objective_names_the_choices():
    with pytest.raises(ValueError, match="head, reward"):
        save_fall(env_config(episode_s=0.1), test_cases("forward")[0], population=2, elites=1, iterations=1,
                  objective="speed")


def test_cli_refuses_an_unknown_env_key(capsys):
    with pytest.raises(SystemExit):
        main(["forward", "--falls", "1", "--env", "reward.head_contakt=2"])
    assert "head_contakt" in capsys.readouterr().err


def test_two_workers_find_what_one_finds_and_the_json_serves_as_demonstrations(tmp_path):
    """--workers splits the falls over processes without changing any fall's search (its seed is
    --seed + its index); each result keeps the best rollout's knots, which train.demos replays."""
    import json

    from safefall.learning.demos import load_demos

    argv = ["forward", "--falls", "3", "--population", "4", "--elites", "2", "--iterations", "1", "--seed", "1",
            "--env", "episode_s=0.8"]
    main(argv + ["--json", str(tmp_path / "one.json")])
    main(argv + ["--json", str(tmp_path / "two.json"), "--workers", "2"])
    one, two = (json.loads((tmp_path / f"{n}.json").read_text())["falls"] for n in ("one", "two"))
    assert [r["knots"] for r in one] == [r["knots"] for r in two]
    assert [r["cost"] for r in one] == [r["cost"] for r in two]
    assert np.asarray(one[0]["knots"]).shape == (8, 8)  # --knots 8 values for each of the 8 motors
    falls, knots = load_demos(tmp_path / "two.json", "forward")
    assert len(falls) == sum(r["best_safe_return"] is not None for r in two) >= 1 and len(knots) == len(falls)


def test_the_demonstration_is_the_head_safe_rollout_of_highest_return():
    """safe_knots replay to best_safe_return: the head-safe rollout the reward likes best, not
    the one sinking the head least (the search's own pick, knots)."""
    from safefall.api import fall_env
    from safefall.reporting.oracle import rollout_costs
    from safefall.simulation.falls import FixedFalls

    cfg = env_config(episode_s=0.3)  # too short to land: every rollout is head-safe
    fall = replace(test_cases("forward")[0], jitter=0.0)
    r = save_fall(cfg, fall, population=6, elites=2, iterations=1, seed=3)
    env = fall_env(cfg, FixedFalls([fall]), num_envs=1, control_hz=float(cfg.control_hz), seed=0)
    _, hit, ret = rollout_costs(env, knot_commands(np.asarray([r["safe_knots"]]), 30))
    env.close()
    assert not hit[0] and ret[0] == pytest.approx(r["best_safe_return"], abs=1e-5)
    assert r["best_safe_return"] >= r["freed_return"]  # the freed command is among the candidates
