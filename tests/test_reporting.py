"""Evaluation and reporting: rubric, figures, sweep, noise, seed summary, video, notebook."""

import json
import os
from pathlib import Path

import numpy as np
import pytest

from safefall.reporting.evaluate import evaluate
from safefall.reporting.plots import evaluation_figures, polar_head_impact, save, seed_summary
from safefall.reporting.rubric import CRITERIA
from safefall.reporting.sweeps import format_seed_table, seed_table

from conftest import ROOT


def _drawn(path: Path, min_ink: float = 0.02) -> bool:
    """A PNG that decodes and has ink on it: at least ``min_ink`` of its pixels are not background."""
    import matplotlib.image as mpimg
    img = mpimg.imread(path)[..., :3]
    return img.shape[0] > 100 and img.shape[1] > 100 and float((img.min(axis=-1) < 0.9).mean()) >= min_ink

T0 = ("- {name: T0, direction_deg: 0, tilt_deg: 10, velocity_mps: 0.4, angular_velocity_radps: 0.8,"
      " mass_kg: 80, arms: mid}\n")


@pytest.fixture(scope="module")
def locked_t0(tmp_path_factory):
    from hydra import compose, initialize_config_dir
    falls = tmp_path_factory.mktemp("falls") / "t0.yaml"
    falls.write_text(T0)
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = compose(config_name="config", overrides=["task=evaluate", "controller=locked", "baseline=freed",
                                                        f"cases={falls}", "env.episode_s=1.0"])
    return evaluate(cfg)


def test_locked_baseline_scores_e2_and_e3_at_one(locked_t0):
    rubric = locked_t0["cases"]["T0"]["rubric"]
    assert locked_t0["cases"]["T0"]["head_hit"]
    assert rubric["E2"] == 1 and rubric["E3"] == 1 and rubric["E6"] == 1
    assert set(CRITERIA) <= set(rubric) and all(rubric[e] in (1, 2, 3) for e in CRITERIA)


def test_results_carry_time_series_and_the_baseline(locked_t0):
    ts = locked_t0["cases"]["T0"]["timeseries"]
    assert len(ts["t"]) == 100 and len(ts["actuator_torque"][0]) == 8  # 1 s at 100 Hz
    assert set(ts["part_heights"]) >= {"head", "pelvis", "knee"}
    assert locked_t0["baseline"]["controller"] == "freed"
    # the locked torques are the lock's spring-damper torques, not zero
    assert np.abs(np.asarray(ts["actuator_torque"])).max() > 1.0


def test_evaluation_figures_are_written(locked_t0, tmp_path):
    paths = evaluation_figures(locked_t0, tmp_path)
    assert {p.name for p in paths} == {"impacts_T0.png", "impacts_by_category.png", "torques_T0.png", "rubric.png"}
    assert all(_drawn(p) for p in paths)


def test_generalisation_sweep_covers_its_grid(tmp_path):
    import subprocess
    import sys
    out = tmp_path / "gen"
    proc = subprocess.run([sys.executable, "run.py", "task=generalise", "controller=freed", "generalise.step_deg=120",
                           "generalise.strengths=2", "env.episode_s=0.3", f"hydra.run.dir={out}"],
                          cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    sweep = json.loads((out / "generalise_freed.json").read_text())
    assert sweep["summary"]["falls"] == 3 * 2 * 3 == len(sweep["falls"])
    assert {f["arms"] for f in sweep["falls"]} == {"mid", "side", "back"}
    assert all(f["head_hic15"] >= 0.0 and f["head_peak_acceleration_g"] > 0.0 for f in sweep["falls"])
    assert sweep["velocities_mps"] == pytest.approx([0.25, 0.30]) and sweep["tilts_deg"] == pytest.approx([2.5, 5.0])
    assert (out / "generalise_locked.csv").read_text().count("\n") == 19  # header + 18 falls
    assert _drawn(out / "figures" / "generalise_freed_head_max_force_N.png")


def test_polar_plot_reads_a_sweep(tmp_path):
    sweep = {"controller": "x", "arm_poses": ["mid"], "directions_deg": [0, 90, 180, 270], "velocities_mps": [0.25, 0.3],
             "falls": [{"arms": "mid", "strength": s, "direction_index": d, "head_max_force_N": float(s + 10 * d)}
                       for s in range(2) for d in range(4)]}
    fig = polar_head_impact(sweep)
    mesh = fig.axes[0].collections[0]
    np.testing.assert_allclose(np.asarray(mesh.get_array()).reshape(2, 4), [[0, 10, 20, 30], [1, 11, 21, 31]])
    assert _drawn(save(fig, tmp_path / "p.png"))


def test_noise_robustness_reports_mean_min_max_over_draws(make_cfg, tmp_path):
    """Appendix A on a policy (the shipped backward controller, which reads its inputs): the
    noise changes what it does, so the draws differ, and each figure is summarised over them."""
    from safefall.reporting.evaluate import make_controller
    from safefall.reporting.sweeps import noise_robustness
    cfg = make_cfg("task=noise", "controller=policy", f"checkpoint={ROOT / 'controllers' / 'backward'}",
                   "direction=backward", "noise.draws=2", "noise.fraction=0.2", "task.control_hz=100", "env.episode_s=1.0",
                   "task.substeps=2", "env.probe_steps=200", "env.probe_envs=4", f"train.probe_cache_dir={tmp_path}")
    result = noise_robustness(cfg, make_controller(cfg))
    assert result["draws"] == 2 and len(result["cases"]) == 9
    forces = [c["categories"][cat]["max_force_N"] for c in result["cases"].values() for cat in c["categories"]]
    assert all(f["min"] <= f["mean"] <= f["max"] for f in forces)
    assert any(f["max"] - f["min"] > 1.0 for f in forces)  # the two draws are not the same fall


def test_seed_summary_takes_median_min_max(tmp_path):
    for seed, hits, v in ((0, 2, 3.0), (1, 4, 4.0), (2, 3, None)):
        d = tmp_path / f"seed={seed}"
        d.mkdir()
        (d / "results.json").write_text(json.dumps({"controller": "policy", "direction": "forward", "cases": {},
                                                    "summary": {"head_hits": hits, "max_head_impact_velocity_mps": v},
                                                    "train": {"selected": {"validation_head_hit_rate": 0.1 * seed}}}))
    table = seed_table(tmp_path)
    g = table["groups"]["policy forward"]
    assert g["seeds"] == 3 and g["head_hits"] == {"median": 3.0, "min": 2.0, "max": 4.0}
    assert g["max_head_impact_velocity_mps"] == {"median": 3.5, "min": 3.0, "max": 4.0}
    assert g["validation_head_hit_rate"] == {"median": 0.1, "min": 0.0, "max": 0.2}
    assert "policy forward" in format_seed_table(table)
    assert save(seed_summary(table), tmp_path / "s.png").exists()
    with pytest.raises(FileNotFoundError, match="no results.json"):
        seed_table(tmp_path / "seed=0" / "nothing")


def test_seed_summary_counts_cases_with_more_torso_waist_impact_than_the_baseline(tmp_path):
    def case(force):
        return {"categories": {"torso_waist": {"max_force_N": force}}}
    results = {"controller": "policy", "direction": "backward", "summary": {"head_hits": 0, "max_head_impact_velocity_mps": None},
               "cases": {"T0": case(10.0), "T_L": case(0.0), "T_R": case(5.0)},
               "baseline": {"cases": {"T0": case(20.0), "T_L": case(0.0), "T_R": case(1.0)}}}
    (tmp_path / "results.json").write_text(json.dumps(results))
    g = seed_table(tmp_path)["groups"]["policy backward"]
    assert g["torso_waist_above_baseline"] == {"median": 1.0, "min": 1.0, "max": 1.0}  # T_R only; equal is not above


def test_render_writes_a_video_and_a_filmstrip(make_cfg, tmp_path):
    from safefall.reporting.evaluate import evaluation_falls, make_controller
    from safefall.reporting.render import render_comparison
    cfg = make_cfg("task=render", "controller=freed", "env.episode_s=0.2", "task.control_hz=100", "render.fps=25",
                   "render.width=160", "render.height=120", "render.filmstrip_s=[0.0,0.1]")
    fall = evaluation_falls(cfg)[0]
    import mujoco
    try:  # can this machine render off-screen at all? (the rest of the test must not be excused)
        mujoco.Renderer(mujoco.MjModel.from_xml_string("<mujoco/>"), 8, 8).close()
    except Exception as err:
        pytest.skip(f"off-screen rendering (MUJOCO_GL={os.environ.get('MUJOCO_GL')}) unavailable: {err}")
    video, strip = render_comparison(cfg, make_controller(cfg), make_controller(make_cfg("controller=locked")), fall,
                                     tmp_path)
    import imageio.v2 as imageio
    frames = imageio.mimread(video)
    assert len(frames) == 6  # 0.2 s at 25 fps, and the first frame
    assert _drawn(strip)


def test_notebook_executes_headless(locked_t0, tmp_path):
    import nbformat
    from nbclient import NotebookClient
    results = tmp_path / "results.json"
    results.write_text(json.dumps(locked_t0))
    nb = nbformat.read(ROOT / "notebooks" / "impact_bars.ipynb", as_version=4)
    os.environ["SAFEFALL_RESULTS"] = str(results)
    try:
        NotebookClient(nb, timeout=120, kernel_name="python3", resources={"metadata": {"path": str(ROOT)}}).execute()
    finally:
        os.environ.pop("SAFEFALL_RESULTS")
    text = "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []))
    assert "head hits 1 of 1" in text
    assert sum("image/png" in o.get("data", {}) for c in nb.cells for o in c.get("outputs", [])) == 2


def test_off_axis_table_pools_both_sides_of_the_fall_axis_per_arm_pose():
    from safefall.reporting.sweeps import off_axis_head_hits
    falls = [{"arms": "mid", "direction_deg": d, "head_hit": hit}
             for d, hit in ((180.0, False), (170.0, False), (195.0, True), (0.0, True), (350.0, True))]
    table = off_axis_head_hits({"falls": falls}, axis_deg=180.0, bin_deg=15.0)
    assert table == {"mid": {0: 0.0, 15: 1.0, 165: 1.0}}  # 170 and 180 on axis, 195 at 15 off, 0 and 350 behind


def test_off_axis_cli_reads_a_stored_sweep(tmp_path, capsys):
    from safefall.reporting.sweeps import main
    falls = [{"arms": "side", "direction_deg": 0.0, "head_hit": True}]
    (tmp_path / "s.json").write_text(json.dumps({"controller": "locked", "falls": falls}))
    main(["off-axis", str(tmp_path / "s.json"), "forward"])
    assert "side" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["off-axis", str(tmp_path / "s.json"), "sideways"])


def _curve(rates):
    return [{"env_steps": 1000 * (i + 1), "wall_clock_s": 60.0 * (i + 1), "validation_head_hit_rate": r,
             "test_head_hits": 3, "test_cases": 9, "train_head_hit_rate": None, "best": i == 0}
            for i, r in enumerate(rates)]


def test_learning_curves_of_many_runs_can_show_validation_alone():
    """Comparing five seeds, three lines each is unreadable: lines=("validation",) draws one line
    per run per axis (plus its selection star) and nothing else."""
    from safefall.reporting.plots import learning_curve_figure
    runs = [(f"seed {s}", _curve([0.5, 0.4, 0.3])) for s in range(5)]
    every = learning_curve_figure(runs)
    only = learning_curve_figure(runs, lines=("validation",))
    assert [len(ax.lines) for ax in every.axes] == [5 * 4] * 2
    assert [len(ax.lines) for ax in only.axes] == [5 * 2] * 2
    with pytest.raises(ValueError, match="valid choices"):
        learning_curve_figure(runs, lines=("returns",))


def test_learning_curve_cli_labels_each_curve(tmp_path, capsys):
    from safefall.reporting.plots import main
    for name in ("a", "b"):
        (tmp_path / f"{name}.json").write_text(json.dumps({"curve": _curve([0.6, 0.2])}))
    out = tmp_path / "lc.png"
    main(["learning-curve", str(out), str(tmp_path / "a.json"), str(tmp_path / "b.json"),
          "--lines", "validation", "--labels", "mirror", "none"])
    assert _drawn(out, 0.005)
    with pytest.raises(SystemExit):
        main(["learning-curve", str(out), str(tmp_path / "a.json"), "--labels", "x", "y"])
    assert "--labels names 2 curves but 1" in capsys.readouterr().err
