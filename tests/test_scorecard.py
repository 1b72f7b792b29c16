"""The scorecard: every criterion of issue 17's bar, read from what a run writes."""

import json
import shutil

import pytest

from safefall.reporting.scorecard import format_scorecards, main, scorecard

from conftest import ROOT


def test_the_shipped_backward_controller_scores_as_its_files_say():
    """Known answer (controllers/backward/results.json and curve.json): 0 of 9 head hits, no
    torso/waist contact, validation 0.031 (8 of 256) at its selected checkpoint and 0.051 (13 of
    256) at its last, within the bar's 0.05 and its hold of 0.05, the motors driving their joints
    at no more than the 10 rad/s no-load speed, and E4 2.8 (mirror-averaged, as it ships) below the
    thesis's 3.0."""
    card = scorecard(ROOT / "controllers" / "backward")
    assert (card["head_hits"], card["cases"], card["torso_waist_above_baseline"]) == (0, 9, 0)
    assert card["validation_selected"] == pytest.approx(8 / 256)
    assert card["validation_last"] == pytest.approx(13 / 256)
    assert 9.0 < card["driven_peak_speed_radps"] <= card["no_load_speed_radps"] == 10.0
    assert card["misses"] == ["E4"]
    assert "0.031 (1,120,000)" in format_scorecards([card])


def _backward_copy(tmp_path):
    """The shipped backward controller's scored files, to edit."""
    run = tmp_path / "run"
    shutil.copytree(ROOT / "controllers" / "backward", run, ignore=shutil.ignore_patterns("*.pt", "generalise_*", "seeds"))
    return run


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
    assert scorecard(run)["misses"] == ["validation_selected", "E4"]  # 0.06 is above the backward bar (0.05)
    _with_validation(run, 0.04)
    assert scorecard(run)["misses"] == ["E4"]


def test_a_motor_driven_past_its_no_load_speed_is_a_miss(tmp_path):
    """The realism bar reads the run's own motor: the shipped backward controller's 10 rad/s
    drive is within a 10 rad/s motor's envelope and outside an 8 rad/s one's."""
    run = _backward_copy(tmp_path)
    assert "driven_peak_speed_radps" not in scorecard(run)["misses"]
    config = (run / "config.yaml").read_text()
    assert "no_load_speed_radps: 10.0" in config
    (run / "config.yaml").write_text(config.replace("no_load_speed_radps: 10.0", "no_load_speed_radps: 8.0"))
    assert "driven_peak_speed_radps" in scorecard(run)["misses"]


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
    """The cases of a mirror-averaged controller are the average's; its curve is the policy's alone."""
    run = _backward_copy(tmp_path)
    assert scorecard(run)["mirror_average"]  # the shipped folder acts mirror-averaged
    assert "(mirror avg)" in format_scorecards([scorecard(run)])
    results = json.loads((run / "results.json").read_text())
    del results["mirror_average"]
    (run / "results.json").write_text(json.dumps(results))
    assert "(mirror avg)" not in format_scorecards([scorecard(run)])


def test_a_run_that_selected_its_checkpoint_mirror_averaged_says_so(tmp_path):
    """train.mirror_average: the validation rates of curve.json are the average's too."""
    from omegaconf import OmegaConf
    run = _backward_copy(tmp_path)
    config = OmegaConf.load(run / "config.yaml")
    OmegaConf.update(config, "train.mirror_average", True, force_add=True)
    OmegaConf.save(config, run / "config.yaml")
    text = format_scorecards([scorecard(run)])
    assert "(mirror avg throughout)" in text and "the validation rates by the policy alone" not in text


def test_a_rubric_mean_below_the_thesiss_outside_the_bar_is_marked_not_missed():
    """Known answer: the shipped backward controller's E1 (2.0) and E3 (2.89: the head's centre
    below 0.3 m in T_AB) are below Table 5.2's 2.7 and 3.0, its E6 (3.0) is not below 2.9; E1
    and E3 are outside issue 17's bar, so they are marked, not misses."""
    card = scorecard(ROOT / "controllers" / "backward")
    assert card["below_thesis"] == ["E1", "E3"]
    assert card["misses"] == ["E4"]
    row = format_scorecards([card]).splitlines()
    assert any("2.00\u2020" in line and "2.89\u2020" in line for line in row)


def test_a_head_kept_high_in_every_case_clears_the_e3_mark(tmp_path):
    run = _backward_copy(tmp_path)
    results = json.loads((run / "results.json").read_text())
    for case in results["cases"].values():
        case["rubric"]["E3"] = 3
    (run / "results.json").write_text(json.dumps(results))
    assert "E3" not in scorecard(run)["below_thesis"]
