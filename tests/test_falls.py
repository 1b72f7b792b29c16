"""Fall scenarios: the training sampler (4.1.2), the nine test cases (4.2), user fall files."""

import json

import numpy as np
import pytest

from safefall.simulation.falls import (ARM_POSES, TEST_CASE_NAMES, FallFileError, FallsConfig, FallSampler, FallSpec, arm_pose,
                            load_falls, test_cases)
from safefall.simulation.model import COCONTRACTED_JOINTS, joint_ranges_deg


@pytest.mark.parametrize("direction,axis", [("forward", 0.0), ("backward", 180.0), ("left", 90.0), ("right", 270.0)])
def test_sampler_stays_in_the_training_ranges(direction, axis):
    falls = FallSampler(direction).sample(np.random.default_rng(0), 300)
    d = np.array([f.direction_deg for f in falls])
    assert np.all(np.abs(d - axis) <= 15.0) and np.ptp(d) > 25.0
    for key, (lo, hi) in {"tilt_deg": (5, 15), "velocity_mps": (0.3, 0.5), "angular_velocity_radps": (0.6, 1.0)}.items():
        v = np.array([getattr(f, key) for f in falls])
        assert v.min() >= lo and v.max() <= hi and np.ptp(v) > 0.8 * (hi - lo)
    ranges = joint_ranges_deg(COCONTRACTED_JOINTS)
    for joint, (lo, hi) in ranges.items():
        v = np.array([f.arms[joint] for f in falls])
        assert v.min() >= lo and v.max() <= hi and np.ptp(v) > 0.8 * (hi - lo)
    assert all(f.jitter == 0.01 for f in falls)


def test_sampler_is_reproducible_under_a_seed():
    s = FallSampler("forward")
    a = s.sample(np.random.default_rng(7), 5)
    b = s.sample(np.random.default_rng(7), 5)
    c = s.sample(np.random.default_rng(8), 5)
    assert a == b
    assert a != c


def test_arms_back_oversampling_is_off_by_default_and_keeps_the_fall_sequence():
    a = FallSampler("forward").sample(np.random.default_rng(3), 20)
    b = FallSampler("forward", FallsConfig(arms_back_fraction=0.0)).sample(np.random.default_rng(3), 20)
    assert a == b


def test_arms_back_oversampling_draws_that_share_of_falls_with_both_arms_behind():
    ranges = joint_ranges_deg(("shoulder2_right", "shoulder2_left"))
    r_mid, l_mid = (0.5 * sum(ranges["shoulder2_right"]), 0.5 * sum(ranges["shoulder2_left"]))
    def behind(falls):  # right arm back at the low end of its range, left at the high end
        return np.mean([f.arms["shoulder2_right"] <= r_mid and f.arms["shoulder2_left"] >= l_mid for f in falls])
    uniform = behind(FallSampler("forward").sample(np.random.default_rng(0), 2000))
    mixed = behind(FallSampler("forward", FallsConfig(arms_back_fraction=0.5)).sample(np.random.default_rng(0), 2000))
    every = behind(FallSampler("forward", FallsConfig(arms_back_fraction=1.0)).sample(np.random.default_rng(0), 200))
    assert abs(uniform - 0.25) < 0.04 and abs(mixed - (0.5 + 0.5 * 0.25)) < 0.04 and every == 1.0
    with pytest.raises(ValueError, match=r"arms_back_fraction must be in \[0, 1\]"):
        FallSampler("forward", FallsConfig(arms_back_fraction=1.5))


def test_strength_diagonal_and_named_arms_are_off_by_default_and_keep_the_fall_sequence():
    a = FallSampler("forward").sample(np.random.default_rng(3), 20)
    b = FallSampler("forward", FallsConfig(strength_diagonal_fraction=0.0, named_arms_fraction=0.0)).sample(
        np.random.default_rng(3), 20)
    assert a == b


def test_strength_diagonal_falls_put_tilt_speed_and_spin_at_one_quantile():
    r = FallsConfig()
    q = lambda x, lim: (x - lim[0]) / (lim[1] - lim[0])  # noqa: E731
    falls = FallSampler("forward", FallsConfig(strength_diagonal_fraction=0.5)).sample(np.random.default_rng(0), 2000)
    on = [abs(q(f.tilt_deg, r.tilt_deg) - q(f.velocity_mps, r.velocity_mps)) < 1e-9
          and abs(q(f.tilt_deg, r.tilt_deg) - q(f.angular_velocity_radps, r.angular_velocity_radps)) < 1e-9
          for f in falls]
    assert abs(np.mean(on) - 0.5) < 0.04
    strongest = [f for f, d in zip(falls, on) if d and q(f.tilt_deg, r.tilt_deg) > 0.9]
    assert len(strongest) > 30  # T_F+'s corner: ~50 of 2000 falls, where uniform draws give ~2


def test_named_arms_falls_start_near_t0_t_as_or_t_ab_arms():
    falls = FallSampler("forward", FallsConfig(named_arms_fraction=1.0, named_arms_jitter_deg=5.0)).sample(
        np.random.default_rng(0), 300)
    poses = {p: arm_pose(p) for p in ARM_POSES}
    nearest = []
    for f in falls:
        dist = {p: max(abs(f.arms[j] - a[j]) for j in a) for p, a in poses.items()}
        assert min(dist.values()) <= 5.0 + 1e-9
        nearest.append(min(dist, key=dist.get))
    assert {p: nearest.count(p) for p in ARM_POSES}.keys() == set(ARM_POSES)
    assert min(nearest.count(p) for p in ARM_POSES) > 70  # each of the three about a third


def test_bad_mix_shares_are_refused_with_the_name():
    with pytest.raises(ValueError, match=r"strength_diagonal_fraction must be in \[0, 1\]"):
        FallSampler("forward", FallsConfig(strength_diagonal_fraction=-0.1))
    with pytest.raises(ValueError, match="named_arms_jitter_deg"):
        FallSampler("forward", FallsConfig(named_arms_jitter_deg=-1.0))


def test_unknown_direction_names_the_valid_choices():
    with pytest.raises(ValueError, match=r"unknown direction 'sideways'.*\['forward', 'left', 'backward', 'right', 'any'\]"):
        FallSampler("sideways")
    with pytest.raises(ValueError, match="valid choices"):
        test_cases("up")


def test_any_direction_draws_falls_all_the_way_round_with_the_other_ranges_unchanged():
    falls = FallSampler("any").sample(np.random.default_rng(0), 2000)
    d = np.array([f.direction_deg for f in falls]) % 360.0
    quarters = np.histogram(d, bins=4, range=(0.0, 360.0))[0] / len(d)
    assert np.all(np.abs(quarters - 0.25) < 0.04)
    tilt = np.array([f.tilt_deg for f in falls])
    assert tilt.min() >= 5.0 and tilt.max() <= 15.0


@pytest.mark.parametrize("direction", ["forward", "backward", "left", "right"])
def test_nine_test_cases_are_named_as_in_the_thesis(direction):
    assert [c.name for c in test_cases(direction)] == list(TEST_CASE_NAMES)
    assert TEST_CASE_NAMES == ("T0", "T_M-", "T_M+", "T_F-", "T_F+", "T_L", "T_R", "T_AS", "T_AB")


def test_t0_is_the_middle_of_every_training_range():
    t0 = test_cases("forward")[0]
    assert (t0.direction_deg, t0.tilt_deg, t0.velocity_mps, t0.angular_velocity_radps, t0.mass_kg) == \
        pytest.approx((0.0, 10.0, 0.4, 0.8, 80.0))
    for joint, (lo, hi) in joint_ranges_deg(COCONTRACTED_JOINTS).items():
        assert t0.arms[joint] == pytest.approx((lo + hi) / 2)
    assert t0.jitter == 0.0
    assert test_cases("backward")[0].direction_deg == 180.0


def _changed(case: FallSpec, t0: FallSpec) -> set[str]:
    a, b = case.to_dict(), t0.to_dict()
    return {k for k in a if k != "name" and a[k] != b[k]}


@pytest.mark.parametrize("direction", ["forward", "backward", "left", "right"])
def test_each_case_changes_one_feature_of_t0(direction):
    cases = {c.name: c for c in test_cases(direction)}
    t0 = cases["T0"]
    assert _changed(cases["T_M-"], t0) == {"mass_kg"} and cases["T_M-"].mass_kg == 70
    assert _changed(cases["T_M+"], t0) == {"mass_kg"} and cases["T_M+"].mass_kg == 90
    soft, hard = cases["T_F-"], cases["T_F+"]
    assert _changed(soft, t0) == _changed(hard, t0) == {"tilt_deg", "velocity_mps", "angular_velocity_radps"}
    assert (soft.tilt_deg, soft.velocity_mps, soft.angular_velocity_radps) == (5, 0.3, 0.6)
    assert (hard.tilt_deg, hard.velocity_mps, hard.angular_velocity_radps) == (15, 0.5, 1.0)
    assert _changed(cases["T_L"], t0) == _changed(cases["T_R"], t0) == {"direction_deg"}
    assert abs(cases["T_L"].direction_deg - t0.direction_deg) == abs(cases["T_R"].direction_deg - t0.direction_deg) == 15
    if direction in ("forward", "backward"):  # T_L falls toward the pilot's left (+y): the direction's sine is positive
        assert np.sin(np.radians(cases["T_L"].direction_deg)) > 0 > np.sin(np.radians(cases["T_R"].direction_deg))
    assert _changed(cases["T_AS"], t0) == _changed(cases["T_AB"], t0) == {"arms"}


def test_sideways_cases_turn_as_forward_does_and_keep_its_arm_poses():
    """Left and right falls: T_L / T_R keep forward's sense of rotation (counter-clockwise / clockwise
    seen from above), and T_AS / T_AB are the same joint angles as forward's."""
    forward = {c.name: c for c in test_cases("forward")}
    for direction, axis, t_l, t_r in (("left", 90.0, 105.0, 75.0), ("right", 270.0, 285.0, 255.0)):
        cases = {c.name: c for c in test_cases(direction)}
        assert (cases["T0"].direction_deg, cases["T_L"].direction_deg, cases["T_R"].direction_deg) == (axis, t_l, t_r)
        assert cases["T_AS"].arms == forward["T_AS"].arms and cases["T_AB"].arms == forward["T_AB"].arms


def test_any_direction_tests_the_four_directions_cases_together():
    cases = test_cases("any")
    assert len(cases) == 36 == len({c.name for c in cases})
    assert cases[0].name == "forward_T0" and cases[-1].name == "right_T_AB"
    assert {c.direction_deg for c in cases if c.name.endswith("_T0")} == {0.0, 90.0, 180.0, 270.0}
    assert [c.to_dict() | {"name": "x"} for c in cases[9:18]] == [c.to_dict() | {"name": "x"} for c in test_cases("left")]


def test_arm_poses_follow_reference_facts():
    side, back = arm_pose("side"), arm_pose("back")
    assert (side["shoulder1_right"], side["shoulder2_right"], side["shoulder1_left"], side["shoulder2_left"]) == (50, -30, -50, 30)
    assert (back["shoulder1_right"], back["shoulder2_right"], back["shoulder1_left"], back["shoulder2_left"]) == (-85, -85, 85, 85)
    assert side["elbow_right"] == back["elbow_left"] == -90
    with pytest.raises(ValueError, match="valid choices"):
        arm_pose("up")


GOOD = {"name": "soft_left", "direction_deg": 30, "tilt_deg": 4, "velocity_mps": 0.3,
        "angular_velocity_radps": 0.5, "mass_kg": 75, "arms": "side"}


def test_user_falls_load_from_yaml_and_json(tmp_path):
    y = tmp_path / "falls.yaml"
    y.write_text("- name: a\n  direction_deg: 10\n  tilt_deg: 5\n  velocity_mps: 0.3\n  angular_velocity_radps: 0.6\n"
                 "  mass_kg: 80\n  arms: {elbow_right: -45}\n")
    j = tmp_path / "falls.json"
    j.write_text(json.dumps({"falls": [GOOD]}))
    (a,) = load_falls(y)
    (b,) = load_falls(j)
    assert a.arms["elbow_right"] == -45 and a.arms["elbow_left"] == arm_pose("mid")["elbow_left"]
    assert b.name == "soft_left" and b.arms == arm_pose("side") and b.mass_kg == 75


@pytest.mark.parametrize("change,message", [
    ({"tilt_deg": None}, r"entry 1 \('bad'\): missing key 'tilt_deg'"),
    ({"mass_kg": "heavy"}, r"entry 1 \('bad'\): key 'mass_kg' must be a finite number"),
    ({"mass_kg": -3}, r"entry 1 \('bad'\): key 'mass_kg' = -3.0 is outside"),
    ({"arms": "up"}, r"entry 1 \('bad'\): key 'arms': unknown arm pose 'up'"),
    ({"arms": {"wrist": 3}}, r"entry 1 \('bad'\): key 'arms': unknown joint 'wrist'"),
    ({"arms": {"elbow_left": 120}}, r"key 'arms': elbow_left = 120 deg is outside its range"),
    ({"speed": 1}, r"entry 1 \('bad'\): unknown key 'speed'"),
])
def test_bad_fall_entry_is_rejected_naming_entry_and_key(tmp_path, change, message):
    bad = {**GOOD, "name": "bad", **change}
    bad = {k: v for k, v in bad.items() if v is not None}
    f = tmp_path / "falls.json"
    f.write_text(json.dumps([GOOD, bad]))
    with pytest.raises(FallFileError, match=message):
        load_falls(f)


def test_unreadable_fall_files_are_rejected(tmp_path):
    with pytest.raises(FallFileError, match="not found"):
        load_falls(tmp_path / "missing.yaml")
    broken = tmp_path / "broken.json"
    broken.write_text("[{")
    with pytest.raises(FallFileError, match="not valid JSON"):
        load_falls(broken)
    empty = tmp_path / "empty.yaml"
    empty.write_text("{}")
    with pytest.raises(FallFileError, match="non-empty list"):
        load_falls(empty)


def test_a_sensed_direction_falls_in_the_sector_of_the_nearest_axis_within_the_half_width():
    from safefall.simulation.falls import nearest_axis

    assert nearest_axis(350.0, ["forward", "left"], 45) == "forward"  # 10 deg off forward, across 0
    assert nearest_axis(50.0, ["forward", "left"], 45) == "left"      # nearer left where sectors meet
    assert nearest_axis(200.0, ["forward", "left"], 45) is None       # outside every sector
    assert nearest_axis(float("nan"), ["forward"], 180) is None        # upright: no direction
    assert nearest_axis(0.0, [], 180) is None


def test_the_strength_curriculum_draws_from_the_bottom_share_of_each_strength_range():
    """env.falls.strength_curriculum_*: at step 0 the falls come from the bottom quarter of the tilt,
    speed and angular-speed ranges, halfway through from the bottom 5/8, after it from all of them."""
    sampler = FallSampler("forward", FallsConfig(strength_curriculum_steps=1000, strength_curriculum_start=0.25))
    rng = np.random.default_rng(0)
    for steps, share in ((0, 0.25), (500, 0.625), (4000, 1.0)):
        assert sampler.set_progress(steps) == share
        falls = sampler.sample(rng, 400)
        for key, (lo, hi) in (("tilt_deg", (5.0, 15.0)), ("velocity_mps", (0.3, 0.5)),
                              ("angular_velocity_radps", (0.6, 1.0))):
            values = [getattr(f, key) for f in falls]
            top = lo + share * (hi - lo)
            assert min(values) >= lo and max(values) <= top and max(values) > top - 0.05 * (hi - lo), (steps, key)


def test_without_progress_reports_a_curriculum_sampler_draws_every_seed_as_before():
    plain, curriculum = FallSampler("forward"), FallSampler("forward", FallsConfig(strength_curriculum_steps=1000))
    assert plain.sample(np.random.default_rng(3), 5) == curriculum.sample(np.random.default_rng(3), 5)


def test_a_curriculum_start_outside_zero_to_one_is_refused(make_cfg):
    from safefall.config import ConfigError, validate
    with pytest.raises(ConfigError, match="strength_curriculum_start"):
        validate(make_cfg("env.falls.strength_curriculum_start=0"))
