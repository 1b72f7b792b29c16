"""The scorecard: every criterion of issue 17's bar, read from what a run writes."""

import json
import shutil

import pytest
from omegaconf import OmegaConf

from safefall.reporting.scorecard import format_scorecards, main, scorecard

from conftest import ROOT


def test_the_shipped_backward_controller_scores_as_its_files_say():
    """Known answer (controllers/backward/results.json and curve.json): 0 of 9 head hits, no
    torso/waist contact, E2 / E4 / E5 at the thesis's 3.0 / 3.0 / 2.0 (mirror-averaged, as it
    ships), the motors driving their joints at no more than the 10 rad/s no-load speed, and
    validation 0.008 (2 of 256) at its selected checkpoint and 0.020 (5 of 256) at its last, within
    the bar's 0.05 and its hold of 0.05: no miss."""
    card = scorecard(ROOT / "controllers" / "backward")
    assert (card["head_hits"], card["cases"], card["torso_waist_above_baseline"]) == (0, 9, 0)
    assert card["validation_selected"] == pytest.approx(2 / 256)
    assert card["validation_last"] == pytest.approx(5 / 256)
    assert 8.5 < card["driven_peak_speed_radps"] <= card["no_load_speed_radps"] == 10.0
    assert [card["rubric"][k] for k in ("E2", "E4", "E5")] == [3.0, 3.0, 2.0]
    assert card["misses"] == []
    assert "0.008 (480,000)" in format_scorecards([card])


def _backward_copy(tmp_path):
    """The shipped backward controller's scored files, to edit."""
    run = tmp_path / "run"
    shutil.copytree(ROOT / "controllers" / "backward", run, ignore=shutil.ignore_patterns("*.pt", "generalise_*", "seeds"))
    return run


def _with_train_mirror_average(run, value: bool) -> None:
    """The copied run's config.yaml with train.mirror_average set (whether its validations were averaged)."""
    config = OmegaConf.load(run / "config.yaml")
    OmegaConf.update(config, "train.mirror_average", value, force_add=True)
    OmegaConf.save(config, run / "config.yaml")


def test_a_collapse_after_selection_is_a_miss(tmp_path):
    run = _backward_copy(tmp_path)
    curve = json.loads((run / "curve.json").read_text())
    curve["curve"].append({**curve["curve"][-1], "validation_head_hit_rate": 0.7})
    (run / "curve.json").write_text(json.dumps(curve))
    assert "validation_last" in scorecard(run)["misses"]


def _with_validation(run, rate):
    curve = json.loads((run / "curve.json").read_text())
    for point in curve["curve"]:
        point["validation_head_hit_rate"] = rate
    curve["selected"]["validation_head_hit_rate"] = rate
    (run / "curve.json").write_text(json.dumps(curve))


def test_a_fix_on_the_files_clears_the_miss(tmp_path):
    run = _backward_copy(tmp_path)
    _with_validation(run, 0.06)
    assert scorecard(run)["misses"] == ["validation_selected"]  # 0.06 is above the backward bar (0.05)
    _with_validation(run, 0.04)
    assert scorecard(run)["misses"] == []


def test_a_motor_driven_past_its_no_load_speed_is_a_miss(tmp_path):
    """The realism bar reads the run's own motor: the shipped backward controller's 10 rad/s
    drive is within a 10 rad/s motor's envelope and outside an 8 rad/s one's."""
    run = _backward_copy(tmp_path)
    assert "driven_peak_speed_radps" not in scorecard(run)["misses"]
    config = (run / "config.yaml").read_text()
    assert "no_load_speed_radps: 10.0" in config
    (run / "config.yaml").write_text(config.replace("no_load_speed_radps: 10.0", "no_load_speed_radps: 8.0"))
    assert "driven_peak_speed_radps" in scorecard(run)["misses"]


def test_a_shipped_folder_reads_its_training_time_from_its_curve(tmp_path):
    """Known answer: a shipped folder's results.json (task=evaluate) holds no training record, so
    steps and minutes come from curve.json's last validation, made as the run stops (681,600 steps,
    56 min for controllers/backward), within the bar's 60 minutes; a run past 60 minutes misses."""
    card = scorecard(ROOT / "controllers" / "backward")
    assert card["steps"] == 681_600 and 54 < card["wall_clock_min"] <= 60
    assert "wall_clock_min" not in card["misses"]
    run = _backward_copy(tmp_path)
    curve = json.loads((run / "curve.json").read_text())
    curve["curve"][-1]["wall_clock_s"] = 61 * 60
    (run / "curve.json").write_text(json.dumps(curve))
    assert "wall_clock_min" in scorecard(run)["misses"]


def test_a_folder_without_results_is_refused_naming_what_writes_them(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main([str(tmp_path)])
    assert "no results.json" in capsys.readouterr().err


def test_an_any_direction_run_is_held_to_each_directions_bar_on_its_cases(tmp_path):
    """Known answer: an `any` results.json made of the forward and backward controllers' cases
    scores, per direction, exactly as those cases do in a run of that direction. Backward's E2 is
    set to 1 in both, so each side has a miss that the comparison must carry over."""
    run = tmp_path / "any"
    run.mkdir()
    merged: dict = {"direction": "any", "controller": "policy", "cases": {}, "baseline": {"cases": {}}}
    own = {}
    for d in ("forward", "backward"):
        r = json.loads((ROOT / "controllers" / d / "results.json").read_text())
        if d == "backward":
            for c in r["cases"].values():
                c["rubric"]["E2"] = 1
        (tmp_path / d).mkdir()
        (tmp_path / d / "results.json").write_text(json.dumps(r))
        own[d] = scorecard(tmp_path / d)
        merged["cases"] |= {f"{d}_{n}": c for n, c in r["cases"].items()}
        merged["baseline"]["cases"] |= {f"{d}_{n}": c for n, c in r["baseline"]["cases"].items()}
    (run / "results.json").write_text(json.dumps(merged))
    card = scorecard(run)
    hits = own["forward"]["head_hits"] + own["backward"]["head_hits"]
    assert (card["head_hits"], card["cases"], card["misses"]) == (hits, 18, [])  # `any` has no bar of its own
    for d in ("forward", "backward"):
        sub = card["by_direction"][d]
        for key in ("head_hits", "cases", "max_head_impact_velocity_mps", "torso_waist_above_baseline", "rubric", "misses"):
            assert sub[key] == own[d][key], (d, key)
    assert "E2" in card["by_direction"]["backward"]["misses"]
    assert "any [forward]" in format_scorecards([card])


def test_a_mirror_averaged_controller_is_marked_so(tmp_path):
    """The cases of a mirror-averaged controller are the average's; its curve is the policy's alone
    (here: the shipped folder as if its run had selected on the policy alone)."""
    run = _backward_copy(tmp_path)
    _with_train_mirror_average(run, False)
    assert scorecard(run)["mirror_average"]  # the shipped folder acts mirror-averaged
    assert "(mirror avg)" in format_scorecards([scorecard(run)])
    results = json.loads((run / "results.json").read_text())
    del results["mirror_average"]
    (run / "results.json").write_text(json.dumps(results))
    assert "(mirror avg)" not in format_scorecards([scorecard(run)])


def test_a_run_that_selected_its_checkpoint_mirror_averaged_says_so(tmp_path):
    """train.mirror_average: the validation rates of curve.json are the average's too."""
    run = _backward_copy(tmp_path)
    _with_train_mirror_average(run, True)
    text = format_scorecards([scorecard(run)])
    assert "(mirror avg throughout)" in text and "the validation rates by the policy alone" not in text


def test_a_rubric_mean_below_the_thesiss_outside_the_bar_is_marked_not_missed():
    """Known answer: the shipped backward controller's E1 (2.0: contact slows the torso only
    slightly) is below Table 5.2's 2.7; its E3 and E6 (3.0) are not below 3.0 and 2.9. E1 is
    outside issue 17's bar, so it is marked, not missed."""
    card = scorecard(ROOT / "controllers" / "backward")
    assert card["below_thesis"] == ["E1"]
    assert "E1" not in card["misses"]
    row = format_scorecards([card]).splitlines()
    assert any("2.00\u2020" in line and "3.00\u2020" not in line for line in row if "backward" in line)


def test_a_head_low_in_one_case_marks_e3(tmp_path):
    """One case with the head's centre below 0.3 m (E3 2) brings the mean to 2.89, below the thesis's 3.0."""
    run = _backward_copy(tmp_path)
    results = json.loads((run / "results.json").read_text())
    assert "E3" not in scorecard(run)["below_thesis"]
    results["cases"]["T_AB"]["rubric"]["E3"] = 2
    (run / "results.json").write_text(json.dumps(results))
    assert scorecard(run)["below_thesis"] == ["E1", "E3"]
