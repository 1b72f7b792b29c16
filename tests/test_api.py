"""The public Python API (safefall.api): what a researcher's own script calls."""

import pytest
import torch

import safefall
from safefall.checkpoint import CheckpointError
from safefall.reporting.evaluate import load_policy
from conftest import ROOT, lowpass_cutoff_hz


def test_test_cases_are_the_nine_of_section_4_2():
    names = [c.name for c in safefall.test_cases("backward")]
    assert names == ["T0", "T_M-", "T_M+", "T_F-", "T_F+", "T_L", "T_R", "T_AS", "T_AB"]
    assert {c.direction_deg for c in safefall.test_cases("backward")} == {180.0, 165.0, 195.0}


def test_an_unknown_direction_names_the_valid_ones():
    with pytest.raises(ValueError, match="sideways.*forward.*backward"):
        safefall.test_cases("sideways")


def test_a_loaded_controller_acts_with_its_mean_action():
    policy = safefall.load_controller(ROOT / "controllers" / "backward")
    env = safefall.make_env("backward", num_envs=3, seed=0)
    td = env.reset()
    first = policy(td.clone())["action"]
    again = policy(td.clone())["action"]
    reference = load_policy(ROOT / "controllers" / "backward").policy(td.clone())["action"]
    assert torch.equal(first, again) and torch.allclose(first, reference)
    assert policy.env_config is not None  # the config.yaml beside policy.pt rides along


def test_a_controller_is_rolled_out_in_the_env_it_was_trained_in():
    """make_env(env=policy.env_config) builds the controller's env: the shipped backward one filters
    its actions at 4.8 Hz (its config.yaml), the defaults at 30 Hz; overrides still apply on top."""
    policy = safefall.load_controller(ROOT / "controllers" / "backward")
    assert lowpass_cutoff_hz(safefall.make_env("backward", env=policy.env_config)) == 4.8
    assert lowpass_cutoff_hz(safefall.make_env("backward")) == 30.0
    assert lowpass_cutoff_hz(safefall.make_env("backward", env=policy.env_config, lowpass_cutoff_hz=10.0)) == 10.0


def test_loading_a_missing_controller_is_a_clear_error(tmp_path):
    with pytest.raises(CheckpointError, match="no policy"):
        safefall.load_controller(tmp_path)


def test_evaluate_reproduces_a_shipped_result_on_one_case():
    """The API scores a fall as task=evaluate did for controllers/forward/results.json."""
    import json
    shipped = json.loads((ROOT / "controllers" / "forward" / "results.json").read_text())["cases"]["T_AS"]
    case = [c for c in safefall.test_cases("forward") if c.name == "T_AS"]
    results = safefall.evaluate(safefall.load_controller(ROOT / "controllers" / "forward"), "forward", cases=case)
    got = results["cases"]["T_AS"]
    assert got["head_hit"] == shipped["head_hit"]
    assert got["bodies"]["head"]["impact_velocity_mps"] == pytest.approx(
        shipped["bodies"]["head"]["impact_velocity_mps"], abs=1e-6)
    assert set(got["rubric"]) == set(shipped["rubric"])


def test_evaluate_takes_a_baseline_by_name():
    case = [c for c in safefall.test_cases("forward") if c.name == "T0"]
    results = safefall.evaluate("locked", "forward", cases=case)
    assert results["controller"] == "locked" and results["cases"]["T0"]["head_hit"]


def test_a_mirror_averaged_controller_is_exactly_mirror_symmetric_and_says_so():
    """load_controller(mirror_average=True): the shipped forward policy, averaged with its mirror
    image, commands M_a a for the mirrored inputs M_o o; evaluate records the option."""
    from tensordict import TensorDict

    from safefall.simulation.env import policy_observation_keys
    from safefall.simulation.model import default_humanoid
    from safefall.simulation.symmetry import action_mirror, observation_mirror

    policy = safefall.load_controller(ROOT / "controllers" / "forward", mirror_average=True)
    h = default_humanoid()
    m_in = observation_mirror(h, policy_observation_keys(bool(policy.env_config.observe_arms)))
    td = safefall.make_env("forward", num_envs=4, seed=0, env=policy.env_config).reset().select("observation")
    twin = TensorDict(observation=m_in(td["observation"]), batch_size=[4])
    torch.testing.assert_close(action_mirror(h)(policy(td.clone())["action"]), policy(twin)["action"], atol=1e-6, rtol=0)
    case = safefall.test_cases("forward")[:1]
    assert safefall.evaluate(policy, "forward", cases=case)["mirror_average"] is True
    assert "mirror_average" not in safefall.evaluate(ROOT / "controllers" / "forward", "forward", cases=case,
                                                      mirror_average=False)


def test_mirror_averaging_a_sideways_controller_is_refused_naming_the_valid_directions(tmp_path):
    """A left-trained policy never saw a right fall's inputs, so its mirror image would act blind."""
    import shutil

    shutil.copy(ROOT / "controllers" / "forward" / "policy.pt", tmp_path / "policy.pt")
    config = (ROOT / "controllers" / "forward" / "config.yaml").read_text()
    config = config.replace("name: forward", "name: left").replace("mirror_average: true", "mirror_average: false")
    (tmp_path / "config.yaml").write_text(config)
    safefall.load_controller(tmp_path)  # loads as it is
    with pytest.raises(ValueError, match="trained on left falls.*'forward', 'backward', 'any'"):
        safefall.load_controller(tmp_path, mirror_average=True)


def test_a_controller_folder_that_records_mirror_averaging_loads_averaged_unless_told_otherwise(tmp_path):
    """controller.mirror_average in a folder's config.yaml is how that controller acts (and was
    measured); an explicit False still gives the policy alone."""
    import shutil

    from safefall.simulation.symmetry import MirrorAveraged

    shutil.copy(ROOT / "controllers" / "forward" / "policy.pt", tmp_path / "policy.pt")
    config = (ROOT / "controllers" / "forward" / "config.yaml").read_text()
    (tmp_path / "config.yaml").write_text(config)  # controller: {name: policy, mirror_average: true}
    assert "mirror_average: true" in config
    assert isinstance(safefall.load_controller(tmp_path), MirrorAveraged)
    assert load_policy(tmp_path).mirror_average
    assert not isinstance(safefall.load_controller(tmp_path, mirror_average=False), MirrorAveraged)
    assert isinstance(safefall.load_controller(ROOT / "controllers" / "backward"), MirrorAveraged)  # its config says so
    (tmp_path / "config.yaml").write_text(config.replace("  mirror_average: true\n", ""))  # a folder that names none
    assert not isinstance(safefall.load_controller(tmp_path), MirrorAveraged)


def test_a_controller_folder_that_records_the_rest_hold_evaluates_with_it_unless_told_otherwise(tmp_path):
    """controller.rest_hold in a folder's config.yaml: the motors hold still once the fall is over,
    in every task and in Python (load_controller's .env_config); results record it; False drops it."""
    import shutil

    from omegaconf import OmegaConf

    shutil.copy(ROOT / "controllers" / "backward" / "policy.pt", tmp_path / "policy.pt")
    config = OmegaConf.load(ROOT / "controllers" / "backward" / "config.yaml")
    assert not config.controller.get("rest_hold") and not config.env.get("rest_hold")
    config.controller.rest_hold = True
    OmegaConf.save(config, tmp_path / "config.yaml")
    assert load_policy(tmp_path).rest_hold and not load_policy(tmp_path, rest_hold=False).rest_hold
    assert not load_policy(ROOT / "controllers" / "backward").rest_hold
    assert safefall.load_controller(tmp_path).env_config.rest_hold is True
    case = safefall.test_cases("backward")[:1]
    held = safefall.evaluate(tmp_path, "backward", cases=case, control_hz=100.0)
    assert held["rest_hold"] is True
    assert "rest_hold" not in safefall.evaluate(tmp_path, "backward", cases=case, control_hz=100.0, rest_hold=False)


def test_a_controller_folder_that_locks_sideways_falls_hands_them_to_the_locked_hold(tmp_path):
    """controller.lock_directions in a folder's config.yaml: a fall sensed near those axes is held
    locked whatever the policy, so two different policies score it the same; results record it,
    and an empty list given in Python drops it."""
    import shutil

    from omegaconf import OmegaConf

    shutil.copy(ROOT / "controllers" / "backward" / "policy.pt", tmp_path / "policy.pt")
    config = OmegaConf.load(ROOT / "controllers" / "backward" / "config.yaml")
    config.controller.lock_directions = ["left", "right"]
    OmegaConf.save(config, tmp_path / "config.yaml")
    assert load_policy(tmp_path).lock_directions == ["left", "right"]
    assert load_policy(tmp_path, lock_directions=[]).lock_directions == []
    assert safefall.load_controller(tmp_path).env_config.lock_directions == ["left", "right"]
    case = safefall.test_cases("left")[:1]
    held = safefall.evaluate(tmp_path, "left", cases=case, control_hz=100.0)
    assert held["lock_directions"] == ["left", "right"] and held["lock_halfwidth_deg"] == 37.5
    # another policy in the same env: controllers/forward runs under firmware limits, which act on the hold too
    other = safefall.evaluate(ROOT / "controllers" / "curves" / "forward-v2-shipped-curriculum-mirror-s2", "left",
                              cases=case, control_hz=100.0, lock_directions=["left"])
    force = lambda r: [b["max_force_N"] for b in r["cases"]["T0"]["bodies"].values()]  # noqa: E731
    assert force(held) == force(other)
    free = safefall.evaluate(tmp_path, "left", cases=case, control_hz=100.0, lock_directions=[])
    assert "lock_directions" not in free and force(free) != force(held)


def test_the_freed_joints_with_a_lock_hand_the_locked_falls_to_the_hold():
    """evaluate("freed", lock_directions=...): the lock is a key of the env the freed joints run in,
    so a left fall near left is held (none of the first three left cases hits the head, against the
    freed joints' 3 of 3, measured)."""
    cases = safefall.test_cases("left")[:3]
    freed = safefall.evaluate("freed", "left", cases=cases, control_hz=100.0)
    held = safefall.evaluate("freed", "left", cases=cases, control_hz=100.0, lock_directions=["left"])
    assert held["summary"]["head_hits"] < freed["summary"]["head_hits"]


def test_a_controller_folder_that_routes_backward_falls_hands_them_to_its_neighbour(tmp_path):
    """controller.route in a folder's config.yaml, its folders relative to it (``../backward``): the
    backward fall is driven by the backward controller, as that controller alone drives it, and the
    results name the route; route={} given in Python drops it."""
    import shutil

    from omegaconf import OmegaConf

    for name in ("forward", "backward"):
        shutil.copytree(ROOT / "controllers" / name, tmp_path / name,
                        ignore=shutil.ignore_patterns("generalise_*", "seeds", "figures", "results.json", "noise.json"))
    config = OmegaConf.load(tmp_path / "forward" / "config.yaml")
    config.controller.route = {"backward": "../backward"}
    OmegaConf.save(config, tmp_path / "forward" / "config.yaml")
    assert load_policy(tmp_path / "forward").routes["backward"].checkpoint == str(tmp_path / "forward" / "../backward")
    assert not load_policy(tmp_path / "forward", route={}).routes
    with pytest.raises(ValueError, match=r"fall state machine.*safefall.evaluate.*route=\{\}"):
        safefall.load_controller(tmp_path / "forward")
    assert safefall.load_controller(tmp_path / "forward", route={}) is not None
    case = safefall.test_cases("backward")[:1]
    routed = safefall.evaluate(tmp_path / "forward", "backward", cases=case, control_hz=100.0)
    own = safefall.evaluate(tmp_path / "backward", "backward", cases=case, control_hz=100.0)
    alone = safefall.evaluate(tmp_path / "forward", "backward", cases=case, control_hz=100.0, route={})
    force = lambda r: [b["max_force_N"] for b in r["cases"]["T0"]["bodies"].values()]  # noqa: E731
    assert force(routed) == force(own) != force(alone)
    assert routed["route"]["backward"]["mirror_average"] is True and "route" not in alone


def test_a_route_to_a_mirrored_controller_drives_a_right_fall_as_that_controller_drives_its_left_twin(tmp_path):
    """controller.route's ``mirror:`` target (``../backward`` in the folder's config.yaml, relative to
    it): the right fall is driven by the backward controller's mirror image, landing as that
    controller lands the fall's mirror image (a 90-deg fall), not as it lands the right fall itself."""
    import shutil
    from dataclasses import replace

    from omegaconf import OmegaConf

    from safefall.simulation.model import load_model
    from safefall.simulation.symmetry import mirror_fall

    for name in ("forward", "backward"):
        shutil.copytree(ROOT / "controllers" / name, tmp_path / name,
                        ignore=shutil.ignore_patterns("generalise_*", "seeds", "figures", "results.json", "noise.json"))
    plain = OmegaConf.load(tmp_path / "backward" / "config.yaml")
    plain.controller.mirror_average, plain.train.mirror_average = False, False  # a policy that is not its own mirror image
    OmegaConf.save(plain, tmp_path / "backward" / "config.yaml")
    config = OmegaConf.load(tmp_path / "forward" / "config.yaml")
    config.controller.route = {"right": "mirror:../backward"}
    OmegaConf.save(config, tmp_path / "forward" / "config.yaml")

    right = safefall.test_cases("right")[:1]
    twin = [replace(mirror_fall(right[0], load_model()), name="T0")]
    routed = safefall.evaluate(tmp_path / "forward", "right", cases=right, control_hz=100.0)
    on_twin = safefall.evaluate(tmp_path / "backward", "left", cases=twin, control_hz=100.0)
    on_right = safefall.evaluate(tmp_path / "backward", "right", cases=right, control_hz=100.0)
    force = lambda r: [c["max_force_N"] for c in r["cases"]["T0"]["categories"].values()]  # noqa: E731
    assert force(routed) == pytest.approx(force(on_twin), rel=1e-4, abs=1e-3)
    assert force(routed) != pytest.approx(force(on_right), rel=1e-2, abs=1.0)
    assert routed["route"]["right"]["mirrored"] is True
    assert routed["route"]["right"]["checkpoint"] == str(tmp_path / "forward" / "../backward")


def test_mirroring_a_controller_that_locks_one_side_is_refused_naming_why():
    """Its mirror image would hold the falls of the other side locked: a clear error, not a silent swap."""
    folder = ROOT / "controllers" / "forward"
    with pytest.raises(ValueError, match=r"locks falls near \['left'\].*mirror image would lock the wrong side"):
        load_policy(folder, lock_directions=["left"], mirrored=True)
    assert load_policy(folder, lock_directions=["left"]).lock_directions == ["left"]
