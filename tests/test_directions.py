"""The fall-direction report: head-hit rate and head impact velocity per direction bin and arm
pose, a controller against locked (issue 18), calibrated on sweeps whose answer is known."""

import json

import numpy as np
import pytest

from safefall.reporting.directions import compare, direction_bin, direction_table, format_report, main, polar_figure


def _sweep(name, hit, velocity=2.0, directions=range(0, 360, 5), poses=("mid", "side", "back"), strengths=2):
    """A sweep over the default grid whose head hits where ``hit(pose, direction, strength)`` says."""
    falls = [{"arms": p, "strength": s, "direction_deg": float(d), "head_hit": bool(hit(p, d, s)),
              "head_impact_velocity_mps": velocity + s if hit(p, d, s) else 0.0}
             for p in poses for s in range(strengths) for d in directions]
    return {"controller": name, "control_hz": 1000.0, "arm_poses": list(poses), "falls": falls}


def test_bins_are_centred_on_the_axes():
    assert [direction_bin(d) for d in (0, 5, 7.4, 7.5, 350, 352.5, 355, -5, 90, 275)] == \
        [0, 0, 0, 15, 345, 0, 0, 0, 90, 270]


def test_a_bin_holds_three_sweep_directions_times_the_strengths_per_pose():
    table = direction_table(_sweep("c", lambda p, d, s: False))
    assert list(table) == ["mid", "side", "back", "all"]
    assert len(table["mid"]) == 24 and {c["falls"] for c in table["mid"].values()} == {6}
    assert {c["falls"] for c in table["all"].values()} == {18}


def test_rate_and_median_velocity_follow_the_hits():
    # the head hits in forward falls (355, 0, 5 deg) at strength 1 only, at 2 + 1 = 3 m/s
    table = direction_table(_sweep("c", lambda p, d, s: s == 1 and (d <= 5 or d >= 355)))
    assert table["mid"][0.0]["head_hit_rate"] == pytest.approx(0.5)
    assert table["mid"][0.0]["median_head_impact_velocity_mps"] == pytest.approx(3.0)
    assert table["mid"][15.0]["head_hit_rate"] == 0.0 and table["mid"][15.0]["median_head_impact_velocity_mps"] is None


def test_worse_marks_only_the_cells_where_the_controller_hits_more_than_locked():
    locked = _sweep("locked", lambda p, d, s: d < 45 or d > 315)  # locked: every fall near forward
    controller = _sweep("c", lambda p, d, s: p == "side" and 85 <= d <= 95)  # saves those, loses left with arms at the sides
    report = compare(controller, locked)
    worse = {(r["arms"], r["direction_deg"]) for r in report["rows"] if r["worse"]}
    assert worse == {("side", 90.0), ("all", 90.0)}
    s = report["summary"]
    assert s["cells"] == 72 and s["cells_worse"] == 1 and s["worse"] == ["side 90"]
    assert s["head_hit_rate"] == pytest.approx(3 / 72 / 3) and s["baseline_head_hit_rate"] == pytest.approx(17 / 72)
    assert s["ratio_to_baseline"] == pytest.approx((1 / 72) / (17 / 72))
    text = format_report(report)
    assert "1.00/0.00*" in text and "1 of 72" in text
    assert format_report(report, markdown=True).startswith("| dir |")


def test_sector_rates_count_the_falls_within_45_deg_of_each_axis():
    from safefall.reporting.directions import sector_rates

    rates = sector_rates(_sweep("c", lambda p, d, s: 135 <= d <= 225))  # every fall near backward hits
    assert rates["backward"] == 1.0 and rates["forward"] == 0.0
    assert rates["left"] == pytest.approx(1 / 19) and rates["right"] == pytest.approx(1 / 19)  # 135 / 225 on the edges


def test_sweeps_of_different_falls_are_refused():
    with pytest.raises(ValueError, match="different falls"):
        compare(_sweep("c", lambda *a: False), _sweep("locked", lambda *a: False, strengths=3))


def test_polar_figure_draws_controller_locked_and_others(tmp_path):
    locked = _sweep("locked", lambda p, d, s: d < 45)
    report = compare(_sweep("c", lambda p, d, s: d > 300), locked)
    other = compare(_sweep("forward", lambda *a: False), locked)
    fig = polar_figure(report, [other])
    assert len(fig.axes) == 4 and [t.get_text() for t in fig.axes[0].get_legend().get_texts()] == ["locked", "forward", "c"]


def test_cli_prints_the_table_and_writes_report_and_figure(tmp_path, capsys):
    a, b = tmp_path / "generalise_policy.json", tmp_path / "generalise_locked.json"
    a.write_text(json.dumps(_sweep("policy", lambda p, d, s: d == 90)))
    b.write_text(json.dumps(_sweep("locked", lambda p, d, s: d == 0)))
    main([str(a), "--baseline", str(b), "--json", str(tmp_path / "r.json"), "--figure", str(tmp_path / "f.png")])
    out = capsys.readouterr().out
    assert f"{tmp_path.name} against locked" in out  # a trained controller is named by its folder
    assert json.loads((tmp_path / "r.json").read_text())["summary"]["cells_worse"] == 3  # each arm pose at 90 deg
    assert (tmp_path / "f.png").stat().st_size > 10_000


def test_cli_names_a_missing_sweep_and_the_command_that_writes_one(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main([str(tmp_path / "nope.json"), "--baseline", str(tmp_path / "nope.json")])
    assert "task=generalise" in capsys.readouterr().err


def test_cli_names_a_hydra_run_by_its_seed_folder_and_date(tmp_path, capsys):
    """A training run's sweep lies in outputs/train/any-seed0/<start time>/: the report calls it
    any-seed0/<date>, as the scorecard does, not by the timestamp alone."""
    run = tmp_path / "any-seed0" / "2026-12-17_03-01-12"
    run.mkdir(parents=True)
    a, b = run / "generalise_policy.json", tmp_path / "generalise_locked.json"
    a.write_text(json.dumps(_sweep("policy", lambda p, d, s: d == 90)))
    b.write_text(json.dumps(_sweep("locked", lambda p, d, s: d == 0)))
    main([str(a), "--baseline", str(b)])
    assert "any-seed0/2026-12-17 against locked" in capsys.readouterr().out


@pytest.mark.parametrize("checkpoint", ["runs/any-mirror-seed2", "runs/any-mirror-seed2/policy.pt"])
def test_cli_names_a_policy_by_the_checkpoint_its_sweep_records(tmp_path, capsys, checkpoint):
    """A sweep written to RUN/sweep/ (hydra.run.dir) records its checkpoint: the report names the
    policy by the checkpoint's folder, not "sweep"."""
    (tmp_path / "sweep").mkdir()
    a, b = tmp_path / "sweep" / "generalise_policy.json", tmp_path / "generalise_locked.json"
    a.write_text(json.dumps(_sweep("policy", lambda p, d, s: d == 90) | {"checkpoint": str(tmp_path / checkpoint)}))
    b.write_text(json.dumps(_sweep("locked", lambda p, d, s: d == 0)))
    main([str(a), "--baseline", str(b)])
    assert "any-mirror-seed2 against locked" in capsys.readouterr().out


def test_cli_says_when_the_policy_acted_mirror_averaged(tmp_path, capsys):
    a, b = tmp_path / "generalise_policy.json", tmp_path / "generalise_locked.json"
    a.write_text(json.dumps(_sweep("policy", lambda p, d, s: d == 90)
                            | {"checkpoint": str(tmp_path / "fwd"), "mirror_average": True}))
    b.write_text(json.dumps(_sweep("locked", lambda p, d, s: d == 0)))
    main([str(a), "--baseline", str(b)])
    assert "fwd mirror-averaged against locked" in capsys.readouterr().out


def test_cli_names_the_axes_a_state_machine_routes_and_which_go_to_a_mirror_image(tmp_path, capsys):
    a, b = tmp_path / "generalise_policy_routed.json", tmp_path / "generalise_locked.json"
    route = {"left": {"controller": "policy", "checkpoint": "side"},
             "right": {"controller": "policy", "mirrored": True, "checkpoint": "side"}}
    a.write_text(json.dumps(_sweep("policy", lambda p, d, s: d == 90) | {"checkpoint": str(tmp_path / "fwd"), "route": route}))
    b.write_text(json.dumps(_sweep("locked", lambda p, d, s: d == 0)))
    main([str(a), "--baseline", str(b)])
    assert "fwd, routing left/right (mirrored) against locked" in capsys.readouterr().out
