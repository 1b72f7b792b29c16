"""Nine-case evaluation of the baselines and its results.json (section 4.2)."""

import json
import subprocess
import sys
from dataclasses import replace

import pytest
import torch

from safefall.reporting.evaluate import evaluate, format_table, make_controller
from safefall.simulation.falls import TEST_CASE_NAMES

from conftest import ROOT

CATEGORIES = ["head", "torso_waist", "pelvis_thighs_upper_arms", "shins_knees_lower_arms"]


def test_results_have_the_documented_keys(make_cfg):
    results = evaluate(make_cfg("controller=freed", "env.episode_s=0.05"))
    assert {"controller", "direction", "control_hz", "cases", "summary"} <= set(results)
    assert results["controller"] == "freed" and results["direction"] == "forward" and results["control_hz"] == 1000
    assert list(results["cases"]) == list(TEST_CASE_NAMES)
    for case in results["cases"].values():
        assert isinstance(case["head_hit"], bool)
        assert list(case["categories"]) == CATEGORIES
        for entry in list(case["bodies"].values()) + list(case["categories"].values()):
            assert {"hit", "max_force_N", "impact_velocity_mps"} <= set(entry)
        assert {"hic15", "peak_acceleration_g"} <= set(case["bodies"]["head"])
        assert {"E1", "E2", "E3", "E4", "E5", "E6"} <= set(case["rubric"])
        assert {"e5_peak_speed_radps", "e5_max_overshoot_deg"} <= set(case["rubric"]["metrics"])
    assert set(results["summary"]) >= {"head_hits", "max_head_impact_velocity_mps", "max_head_hic15"}
    json.dumps(results)  # serialisable
    assert "T_AB" in format_table(results)


def _t0_file(tmp_path):
    """A cases file holding the forward T0 fall alone (section 4.2's first case)."""
    falls = tmp_path / "t0.yaml"
    falls.write_text("- {name: T0, direction_deg: 0, tilt_deg: 10, velocity_mps: 0.4, angular_velocity_radps: 0.8,"
                     " mass_kg: 80, arms: mid}\n")
    return falls


def test_locked_baseline_hits_its_head_in_a_forward_t0_fall(make_cfg, tmp_path):
    falls = _t0_file(tmp_path)
    results = evaluate(make_cfg("controller=locked", f"cases={falls}", "env.episode_s=1.0"))
    head = results["cases"]["T0"]["bodies"]["head"]
    assert head["hit"] and head["impact_velocity_mps"] > 2.5
    assert results["summary"]["head_hits"] == 1
    # the head's impact shows in its accelerometer: tens of g and a HIC15 well above a no-impact fall's
    assert head["peak_acceleration_g"] > 30 and head["hic15"] > 50


def test_unknown_controller_names_the_choices():
    from omegaconf import OmegaConf
    with pytest.raises(ValueError, match=r"valid choices: \['freed', 'locked', 'policy'\]"):
        make_controller(OmegaConf.create({"controller": {"name": "magic"}}))


def _run(*args, timeout=120):
    return subprocess.run([sys.executable, "run.py", *args], cwd=ROOT, capture_output=True, text=True, timeout=timeout)


def test_cli_writes_results_json_into_the_hydra_run_dir(tmp_path):
    out = tmp_path / "run"
    proc = _run("task=evaluate", "controller=freed", "direction=backward", "env.episode_s=0.02",
                f"hydra.run.dir={out}")
    assert proc.returncode == 0, proc.stderr
    results = json.loads((out / "results.json").read_text())
    assert results["direction"] == "backward" and results["controller"] == "freed"
    assert "head hits:" in proc.stdout


def test_cli_rejects_an_unknown_direction_listing_the_choices(tmp_path):
    proc = _run("task=evaluate", "direction=sideways", f"hydra.run.dir={tmp_path}")
    assert proc.returncode != 0
    assert "direction/sideways" in proc.stderr and "\tbackward\n\tforward" in proc.stderr


def test_cli_rejects_a_bad_fall_file_naming_entry_and_key(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("- {name: x, direction_deg: 0, tilt_deg: 10, velocity_mps: 0.4, mass_kg: 80, arms: mid}\n")
    proc = _run("task=evaluate", f"cases={bad}", f"hydra.run.dir={tmp_path / 'run'}")
    assert proc.returncode != 0
    assert "entry 0 ('x'): missing key 'angular_velocity_radps'" in proc.stderr


def test_a_policy_is_evaluated_on_the_direction_it_was_trained_on_unless_one_is_named(tmp_path):
    out = tmp_path / "run"
    proc = _run("task=evaluate", "controller=policy", f"checkpoint={ROOT / 'controllers' / 'backward'}",
                "env.episode_s=0.02", "baseline=null", f"hydra.run.dir={out}")
    assert proc.returncode == 0, proc.stderr
    assert json.loads((out / "results.json").read_text())["direction"] == "backward"
    assert "direction=backward: the falls" in proc.stdout


def test_a_named_direction_tests_a_policy_off_the_falls_it_was_trained_on(make_cfg):
    from safefall.tasks import follow_policy_direction
    cfg = make_cfg("task=evaluate", "controller=policy", f"checkpoint={ROOT / 'controllers' / 'backward'}",
                   "direction=forward")
    assert follow_policy_direction(cfg, ["direction=forward"]).direction.name == "forward"
    assert follow_policy_direction(cfg, []).direction.name == "backward"


@pytest.mark.slow
@pytest.mark.parametrize("direction", ["forward", "backward", "any"])
def test_a_shipped_controller_reproduces_its_results(make_cfg, direction):
    """controllers/<direction>/results.json is what `task=evaluate` gives on a clean checkout, case
    by case (impacts, head injury, rubric): python -m pytest -m slow. Exact on the machine that
    wrote the file; on another CPU the policy's float rounding differs in the 7th digit (measured:
    backward's HIC15 51.909516 against 51.909522), so numbers are held to 1e-5 relative and the
    2-decimal time series to one step of their rounding, while every hit, rubric score and string
    must be equal."""
    import json

    from conftest import ROOT
    from safefall.reporting.evaluate import evaluate
    folder = ROOT / "controllers" / direction
    results = evaluate(make_cfg("task=evaluate", "controller=policy", f"checkpoint={folder}", f"direction={direction}"))
    saved = json.loads((folder / "results.json").read_text())
    again = json.loads(json.dumps(results))
    for part in ("cases", "summary"):
        _assert_same_result(again[part], saved[part], part)
    _assert_same_result(again["baseline"]["cases"], saved["baseline"]["cases"], "baseline")


def _assert_same_result(got, saved, path: str) -> None:
    """Equal structure, equal booleans / integers / strings, floats within rounding."""
    if isinstance(saved, dict):
        assert isinstance(got, dict) and got.keys() == saved.keys(), path
        for key in saved:
            _assert_same_result(got[key], saved[key], f"{path}/{key}")
    elif isinstance(saved, list):
        assert isinstance(got, list) and len(got) == len(saved), path
        for i, (g, s) in enumerate(zip(got, saved)):
            _assert_same_result(g, s, f"{path}[{i}]")
    elif isinstance(saved, float) and not isinstance(got, bool):
        assert got == pytest.approx(saved, rel=1e-5, abs=0.011 if "/timeseries/" in path else 1e-9), path
    else:
        assert got == saved, path


def test_a_right_fall_is_the_mirror_image_of_a_left_fall():
    """The model is left-right symmetric, so locked's right T0 / T_AS must land as its left ones do
    (and right T_R as left T_L): a check on the sideways directions and on the model at once."""
    import safefall

    cases = lambda d: [c for c in safefall.test_cases(d) if c.name in ("T0", "T_L", "T_R", "T_AS")]  # noqa: E731
    left = safefall.evaluate("locked", "left", cases("left"), control_hz=100)["cases"]
    right = safefall.evaluate("locked", "right", cases("right"), control_hz=100)["cases"]
    for l_name, r_name in (("T0", "T0"), ("T_AS", "T_AS"), ("T_L", "T_R"), ("T_R", "T_L")):
        for cat, impact in left[l_name]["categories"].items():
            assert right[r_name]["categories"][cat]["max_force_N"] == pytest.approx(impact["max_force_N"], rel=0.02, abs=1.0)
    assert left["T0"]["categories"]["pelvis_thighs_upper_arms"]["max_force_N"] > 1000  # it does land on its side


@pytest.mark.parametrize("envelope", [True, False])
def test_the_motor_envelope_bounds_the_driven_joint_speed(make_cfg, tmp_path, envelope):
    """Calibration of the realism criterion "peak actuated joint speed within the motor envelope":
    full torque on every motor drives the joints to the 10 rad/s no-load speed and no further with
    the envelope, and far past it with the thesis's ideal torque source."""
    from safefall.reporting.evaluate import Controller

    falls = _t0_file(tmp_path)
    cfg = make_cfg("controller=freed", f"cases={falls}", "env.episode_s=0.6", f"env.motor.envelope={envelope}",
                   "baseline=null")
    full = Controller("full", "motors", lambda td: td.set("action", -torch.ones(*td["observation"].shape[:-1], 8)))
    driven = evaluate(cfg, full)["cases"]["T0"]["rubric"]["metrics"]["e5_driven_peak_speed_radps"]
    if envelope:
        assert 9.0 < driven <= 10.0
    else:
        assert driven > 20.0


@pytest.mark.parametrize("env_keys", [{"hold_residual": 1.0}, {"setpoint": {"enabled": True}}], ids=["residual", "setpoint"])
def test_the_freed_baseline_drops_a_runs_hold_residual_and_set_points(env_keys):
    """A run trained with env.hold_residual or env.setpoint still compares against freed joints
    (no motor torque), not against the hold or the mid-range targets its own zero action would give."""
    from omegaconf import OmegaConf

    from safefall.api import env_config
    from safefall.reporting.evaluate import make_controller, run_falls
    from safefall.simulation.falls import test_cases

    falls = test_cases("left")[:1]  # T0: freed hits the head, locked does not
    freed = make_controller(OmegaConf.create({"controller": {"name": "freed"}}))
    held, _ = run_falls(env_config(**env_keys), freed, falls, control_hz=100.0, substeps=2, seed=0)
    plain, _ = run_falls(env_config(), freed, falls, control_hz=100.0, substeps=2, seed=0)
    assert held["T0"]["bodies"] == plain["T0"]["bodies"] and held["T0"]["head_hit"]


def test_a_route_hands_each_fall_to_the_controller_nearest_its_sensed_direction():
    """controller.route's state machine: a fall within the half-width of a routed axis goes to that
    axis's controller (the nearest axis's where sectors overlap), every other fall, and an upright
    one (no direction), to the controller itself."""
    from safefall.reporting.evaluate import baseline_controller

    freed, locked = baseline_controller("freed"), baseline_controller("locked")
    routed = replace(freed, routes={"backward": locked, "left": replace(locked, name="left")}, route_halfwidth_deg=60)
    groups = {sub.name: idx for sub, idx in routed.split([0.0, 179.0, 125.0, 140.0, 95.0, float("nan"), 235.0, 250.0])}
    assert groups == {"freed": [0, 5, 7], "locked": [1, 3, 6], "left": [2, 4]}
    assert all(not sub.routes for sub, _ in routed.split([0.0, 180.0]))


def test_a_routed_controller_scores_each_fall_as_its_own_controller_does():
    """Routing freed's backward falls to locked: the backward fall reads locked's impacts and the
    forward one freed's, each as if run alone; results record the route."""
    import safefall

    falls = [safefall.test_cases("forward")[0], replace(safefall.test_cases("backward")[0], name="B0")]
    routed = safefall.evaluate("freed", cases=falls, control_hz=100.0, route={"backward": "locked"})
    freed = safefall.evaluate("freed", cases=falls, control_hz=100.0)
    locked = safefall.evaluate("locked", cases=falls[1:], control_hz=100.0)
    forces = lambda case: [b["max_force_N"] for b in case["bodies"].values()]  # noqa: E731
    assert forces(routed["cases"]["T0"]) == forces(freed["cases"]["T0"])
    assert forces(routed["cases"]["B0"]) == forces(locked["cases"]["B0"]) != forces(freed["cases"]["B0"])
    assert routed["cases"]["B0"]["rubric"]["E6"] == locked["cases"]["B0"]["rubric"]["E6"]
    assert routed["route"] == {"backward": {"controller": "locked"}} and routed["route_halfwidth_deg"] == 45.0


def test_a_routed_locked_controller_is_compared_with_plain_locked(make_cfg, tmp_path):
    """baseline=locked beside controller=locked with a route: the baseline is the plain locked joints
    (head hit in T0, measured above), not the routed controller (freed, which routes T0 here)."""
    cfg = make_cfg("controller=locked", "controller.route={forward:freed}", "baseline=locked", f"cases={_t0_file(tmp_path)}",
                   "env.episode_s=1.0", "task.control_hz=100")
    results = evaluate(cfg)
    assert results["route"] == {"forward": {"controller": "freed"}}
    assert results["baseline"]["controller"] == "locked" and "route" not in results["baseline"]
    forces = lambda r: [b["max_force_N"] for b in r["cases"]["T0"]["bodies"].values()]  # noqa: E731
    assert forces(results) != forces(results["baseline"])


def test_the_noise_test_refuses_a_routed_controller_naming_why(make_cfg):
    """Appendix A's noise scales with one env's inputs; a routed controller's falls run in several."""
    from safefall.reporting.sweeps import noise_robustness

    cfg = make_cfg("task=noise", "controller=locked", "controller.route={backward:freed}")
    with pytest.raises(ValueError, match=r"task=noise.*\['backward'\].*run task=noise on each"):
        noise_robustness(cfg, make_controller(cfg))
