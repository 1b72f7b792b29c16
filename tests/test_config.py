"""Configuration: defaults from the thesis, errors that name the key."""

import pytest
from omegaconf import OmegaConf
from hydra.errors import ConfigCompositionException
from omegaconf.errors import ConfigAttributeError, ValidationError

from safefall.config import ConfigError, load_run_config, validate
from conftest import ROOT


def test_defaults_are_the_thesis_values(make_cfg):
    cfg = make_cfg()
    assert cfg.env.control_hz == 100 and cfg.env.substeps == 2 and cfg.env.episode_s == 2.0
    assert cfg.env.lowpass_cutoff_hz == 30 and list(cfg.env.falls.mass_kg) == [70, 90]
    assert (cfg.env.reward.impact, cfg.env.reward.energy, cfg.env.reward.head, cfg.env.reward.actuation) == \
        (3e-6, 2.0, 0.2, 5e-3)
    assert cfg.env.reward.upright == 0.0  # not in the thesis: off
    assert cfg.task.control_hz == 1000 and cfg.controller.name == "locked" and cfg.direction.name == "forward"
    validate(cfg)


@pytest.mark.parametrize("override,key", [
    ("env.num_envs=0", "env.num_envs"),
    ("env.episode_s=-1", "env.episode_s"),
    ("env.falls.mass_kg=[90,70]", "env.falls.mass_kg"),
    ("env.input_noise=-0.1", "env.input_noise"),
    ("env.falls.arms_back_fraction=1.5", "env.falls.arms_back_fraction"),
    ("env.falls.strength_diagonal_fraction=2", "env.falls.strength_diagonal_fraction"),
    ("env.falls.named_arms_fraction=-0.5", "env.falls.named_arms_fraction"),
    ("env.falls.named_arms_jitter_deg=-1", "env.falls.named_arms_jitter_deg"),
    ("env.reward.upright=-0.1", "env.reward.upright"),
    ("task.control_hz=0", "task.control_hz"),
    ("env.actuation_delay_ms=-1", "env.actuation_delay_ms"),
    ("env.actuation_delay_ms=3", "env.actuation_delay_ms"),
    ("env.output_noise=-0.1", "env.output_noise"),
    ("env.hold_residual=-1", "env.hold_residual"),
    ("env.rest_hold_speed_mps=2", "env.rest_hold_speed_mps"),
    ("env.rest_hold_dwell_s=-1", "env.rest_hold_dwell_s"),
    ("env.lock_halfwidth_deg=0", "env.lock_halfwidth_deg"),
    ("controller.lock_halfwidth_deg=200", "controller.lock_halfwidth_deg"),
    ("controller.lock_directions=[left]", "controller.lock_directions"),
    ("controller.route_halfwidth_deg=0", "controller.route_halfwidth_deg"),
    ("train.mirror_fraction=1.5", "train.mirror_fraction"),
    ("controller.mirror_average=true", "controller.mirror_average"),
    ("env.motor.no_load_speed_radps=0", "env.motor.no_load_speed_radps"),
    ("env.motor.speed_limit_radps=-1", "env.motor.speed_limit_radps"),
    ("env.motor.soft_end_deg=15", "env.motor.soft_end_deg"),
    ("env.motor.speed_limit_band_radps=-1", "env.motor.speed_limit_band_radps"),
    ("env.motor.soft_end_deg_by_joint.knee=12", "needs env.motor.soft_end_deg"),
    (("env.motor.soft_end_deg=8", "env.motor.soft_end_deg_by_joint.hip_x=16"), "env.motor.soft_end_deg_by_joint.hip_x"),
    (("env.motor.speed_limit_radps=3", "env.motor.speed_limit_band_radps=3"), "speed_limit_band_radps=3"),
    ("env.motor.limit_damping_nms_per_rad=-1", "env.motor.limit_damping_nms_per_rad"),
    ("env.setpoint.margin_deg=15", "env.setpoint.margin_deg"),
    ("env.setpoint.stiffness_nm_per_rad=0", "env.setpoint.stiffness_nm_per_rad"),
    ("env.setpoint.max_rate_radps=0", "env.setpoint.max_rate_radps"),
    ("device=tpu", "device"),
    ("agent.update_order=together", "agent.update_order"),
    ("agent.n_step=0", "agent.n_step"),
])
def test_bad_values_are_rejected_naming_the_key(make_cfg, override, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.").replace("[", r"\[")):
        validate(make_cfg(*((override,) if isinstance(override, str) else override)))


def test_a_set_point_action_and_a_torque_residual_are_rejected_together(make_cfg):
    with pytest.raises(ConfigError, match=r"env\.setpoint\.enabled.*env\.hold_residual"):
        validate(make_cfg("env.setpoint.enabled=true", "env.hold_residual=0.5"))


def test_set_points_reject_the_oracles_torque_demonstrations(make_cfg, tmp_path):
    demos = tmp_path / "oracle.json"
    demos.write_text("{}")
    with pytest.raises(ConfigError, match=r"train\.demos.*env\.setpoint\.enabled"):
        validate(make_cfg("env.setpoint.enabled=true", f"train.demos={demos}"))


@pytest.mark.parametrize("key", ["env.lock_directions", "controller.lock_directions"])
def test_a_lock_direction_outside_the_four_axes_is_rejected_naming_the_valid_ones(make_cfg, key):
    with pytest.raises(ConfigError, match=rf"{key.replace('.', chr(92) + '.')}.*'up'.*\['forward', 'left', 'backward', 'right'\]"):
        validate(make_cfg(f"{key}=[left,up]", *(["controller=policy", "checkpoint=x"] if key.startswith("controller") else [])))


def test_wrong_types_are_rejected_at_composition(make_cfg):
    with pytest.raises(ConfigCompositionException, match="num_envs") as info:
        make_cfg("env.num_envs=many")
    assert isinstance(info.value.__cause__, ValidationError)  # the structured schema's type check


def test_a_direction_outside_the_group_is_rejected(make_cfg):
    cfg = make_cfg()
    OmegaConf.update(cfg, "direction.name", "sideways")
    with pytest.raises(ConfigError, match=r"direction.name='sideways'.*\['any', 'backward', 'forward', 'left', 'right'\]"):
        validate(cfg)


def test_unknown_keys_are_rejected(make_cfg):
    with pytest.raises(ConfigCompositionException, match="env.buffer") as info:
        make_cfg("env.buffer=3")
    assert isinstance(info.value.__cause__, ConfigAttributeError)  # the structured schema has no such key


def test_an_older_run_config_loads_with_todays_defaults_for_new_keys(make_cfg, tmp_path):
    """Run directories and shipped controllers outlive schema changes (validation, evaluation)."""
    saved = OmegaConf.to_container(make_cfg("agent.hidden_units=64"), resolve=True)
    del saved["train"]["validation_hz"], saved["env"]["falls"]["arms_back_fraction"]
    (tmp_path / "config.yaml").write_text(OmegaConf.to_yaml(saved))
    cfg = load_run_config(tmp_path / "config.yaml")
    assert cfg.train.validation_hz is None and cfg.env.falls.arms_back_fraction == 0.0
    assert cfg.agent.hidden_units == 64
    validate(cfg)


def test_caps_temporal_smoothness_with_n_step_transitions_is_rejected(make_cfg):
    """CAPS's temporal term reads the stored next state as one control step on; n-step moves it."""
    with pytest.raises(ConfigError, match=r"agent\.n_step"):
        validate(make_cfg("agent.n_step=3", "agent.loss=fused", "agent.caps_temporal=0.5"))
    validate(make_cfg("agent.n_step=3", "agent.loss=fused", "agent.caps_spatial=0.5"))


def test_mirror_averaged_selection_on_a_sideways_direction_is_refused_naming_the_valid_ones(make_cfg):
    with pytest.raises(ConfigError, match=r"train\.mirror_average.*right falls.*\['forward', 'backward', 'any'\]"):
        validate(make_cfg("direction=right", "train.mirror_average=true"))
    validate(make_cfg("direction=backward", "train.mirror_average=true"))


def test_mirror_augmentation_on_a_sideways_direction_is_refused_naming_the_valid_ones(make_cfg):
    """A left fall reflected is a right fall: off the left training distribution."""
    with pytest.raises(ConfigError, match=r"left fall into a right one.*\['forward', 'backward', 'any'\]"):
        validate(make_cfg("direction=left", "train.mirror_fraction=0.5"))
    validate(make_cfg("direction=any", "train.mirror_fraction=0.5"))


@pytest.mark.parametrize("override, named", [("agent.lr_decay_steps=-1", "agent.lr_decay_steps"),
                                             ("agent.lr_decay_to=0", r"agent\.lr_decay_to=0.*\(0, 1\]")])
def test_a_learning_rate_decay_outside_its_range_is_refused(make_cfg, override, named):
    with pytest.raises(ConfigError, match=named):
        validate(make_cfg(override))


@pytest.mark.parametrize("route,message", [
    ("{sideways:locked}", r"controller\.route: unknown direction 'sideways'.*\['forward', 'left', 'backward', 'right'\]"),
    ("{left:no/such/folder}", r"controller\.route\.left='no/such/folder'.*valid choices: locked, freed"),
    ("[left]", r"controller\.route=.*must map fall axes to controllers"),
    ("{right:'mirror:locked'}", r"controller\.route\.right='mirror:locked': locked is its own mirror image"),
    ("{right:'mirror:no/such/folder'}", r"controller\.route\.right='mirror:no/such/folder'.*no such controller folder.*mirror:<folder>"),
])
def test_a_route_maps_fall_axes_to_controllers_that_exist(make_cfg, route, message):
    with pytest.raises(ConfigError, match=message):
        validate(make_cfg(f"controller.route={route}"))


def test_a_route_to_locked_and_a_controller_folder_is_valid(make_cfg):
    backward = ROOT / "controllers" / "backward"
    cfg = make_cfg(f"controller.route={{left:locked,backward:{backward}}}", "controller.route_halfwidth_deg=30")
    validate(cfg)
    assert dict(cfg.controller.route) == {"left": "locked", "backward": str(backward)}
    mirrored = make_cfg(f"controller.route={{right:'mirror:{backward}'}}")
    validate(mirrored)
    assert dict(mirrored.controller.route) == {"right": f"mirror:{backward}"}
