"""Validation falls: drawn from the training distribution with their own seed; what selects the
shipped checkpoint (section 4.1.2 ranges, issue 5)."""

import pytest

from safefall.simulation.falls import FallsConfig
from safefall.reporting.validation import Score, validation_falls


def test_validation_falls_are_reproducible_from_their_seed():
    a = validation_falls("forward", FallsConfig(), 16, seed=7)
    b = validation_falls("forward", FallsConfig(), 16, seed=7)
    c = validation_falls("forward", FallsConfig(), 16, seed=8)
    assert a == b and a != c


def test_validation_falls_cover_the_training_ranges_mass_included():
    r = FallsConfig()
    falls = validation_falls("backward", r, 200, seed=0)
    assert all(165.0 <= f.direction_deg <= 195.0 for f in falls)
    assert all(r.tilt_deg[0] <= f.tilt_deg <= r.tilt_deg[1] for f in falls)
    assert all(r.velocity_mps[0] <= f.velocity_mps <= r.velocity_mps[1] for f in falls)
    masses = [f.mass_kg for f in falls]
    assert min(masses) < 72 and max(masses) > 88  # drawn over 70-90 kg, not fixed at the middle
    assert all(f.jitter == r.jitter for f in falls)  # the training falls' jitter too


def test_validation_falls_come_from_the_training_distribution_with_its_deviations():
    """Checkpoints are chosen on the distribution the policy trains on (issue 5), mixes included."""
    mixed = FallsConfig(strength_diagonal_fraction=1.0, named_arms_fraction=1.0)
    falls = validation_falls("forward", mixed, 16, seed=7)
    assert falls != validation_falls("forward", FallsConfig(), 16, seed=7)
    r = FallsConfig()
    for f in falls:  # every fall on the strength diagonal: tilt and speed at one quantile
        u = (f.tilt_deg - r.tilt_deg[0]) / (r.tilt_deg[1] - r.tilt_deg[0])
        assert (f.velocity_mps - r.velocity_mps[0]) / (r.velocity_mps[1] - r.velocity_mps[0]) == pytest.approx(u)


def test_fewer_validation_head_hits_win_then_slower_head_impacts():
    base = Score(0.5, 2.0, 3, 9)
    assert Score(0.25, 3.0, 9, 9).better_than(base)  # test-case hits play no part
    assert Score(0.5, 1.5, 9, 9).better_than(base)
    assert not Score(0.5, 2.0, 0, 9).better_than(base)
    assert base.better_than(None)


def test_validation_falls_run_at_the_training_rate_and_test_cases_at_1_khz(make_cfg):
    from safefall.reporting.validation import Validator
    v = Validator(make_cfg("train.validation_falls=3"))
    assert v.validation_rate == (100.0, 2) and v.test_rate == (1000.0, 1)
    assert len(v.falls) == 3 and [c.name for c in v.cases][0] == "T0"
    assert Validator(make_cfg("train.validation_hz=1000")).validation_rate == (1000.0, 1)


def test_episode_sums_split_the_reward_by_head_hit(make_cfg):
    """Locked joints on three validation falls: every reward term and the torso tilt are summed
    per fall; the locked baseline pays no actuation, and a fall's torso ends tilted."""
    from omegaconf import OmegaConf

    from safefall.reporting.evaluate import make_controller
    from safefall.simulation.reward import TERMS
    from safefall.reporting.validation import Validator, sums_by_head_hit
    cfg = make_cfg("train.validation_falls=3")
    v = Validator(cfg)
    cases = v.run(make_controller(OmegaConf.merge(cfg, {"controller": {"name": "locked"}})), sums=True)
    for case in cases.values():
        assert set(case["episode_sums"]) == {*TERMS, "torso_tilt"}
        assert case["episode_sums"]["actuation"] == 0.0 and case["episode_sums"]["upright"] == 0.0
        assert case["episode_sums"]["torso_tilt"] > 10.0  # 200 steps, most of them lying down
    table = sums_by_head_hit(cases)
    assert set(table["impact"]) == {"head_hit", "no_head_hit"}
    assert "episode_sums" not in v.run(make_controller(OmegaConf.merge(cfg, {"controller": {"name": "locked"}})))[
        next(iter(cases))]


def test_the_validation_report_reruns_a_controllers_falls_at_the_test_rate(capsys):
    """`python -m safefall.reporting.validation DIR --hz 1000`: the same validation falls at the test cases'
    rate, so a ranking made at the training rate can be checked where the controller is scored."""
    from conftest import ROOT
    from safefall.reporting.validation import main
    main([str(ROOT / "controllers" / "forward"), "--falls", "2", "--hz", "1000"])
    out = capsys.readouterr().out
    assert out.startswith("forward, 2 validation falls at 1000 Hz; overall head-hit rate: policy")


@pytest.mark.parametrize("direction,expected", [("forward", 0.0), ("backward", 1.0)])
def test_the_torso_waist_contact_rate_reads_locked_falls_as_known(make_cfg, direction, expected):
    """Calibration on known answers: in T0 locked joints fall forward onto the head with the torso
    and waist off the floor, and backward onto the torso and waist (controllers/*/results.json's
    baselines: 0 of 9 forward cases, 8 of 9 backward)."""
    from omegaconf import OmegaConf

    from safefall.reporting.evaluate import make_controller, run_falls
    from safefall.reporting.validation import Validator, torso_waist_contact_rate
    cfg = make_cfg(f"direction={direction}", "train.validation_falls=2")
    v = Validator(cfg)
    cases = [c for c in v.cases if c.name == "T0"]
    locked = make_controller(OmegaConf.merge(cfg, {"controller": {"name": "locked"}}))
    results, _ = run_falls(cfg.env, locked, cases, control_hz=v.test_rate[0], substeps=v.test_rate[1], seed=v.seed)
    assert torso_waist_contact_rate(results, cases) == expected


def test_the_torso_waist_contact_rate_counts_falls_above_the_force_threshold():
    from safefall.reporting.validation import torso_waist_contact_rate
    falls = validation_falls("forward", FallsConfig(), 4, seed=0)
    forces = dict(zip([f.name for f in falls], (0.0, 12.5, 0.0, 800.0)))
    results = {n: {"categories": {"torso_waist": {"max_force_N": F}}} for n, F in forces.items()}
    assert torso_waist_contact_rate(results, falls) == 0.5
    assert torso_waist_contact_rate(results, falls, above_n=100.0) == 0.25


def test_near_case_falls_are_jittered_copies_of_each_test_case():
    from safefall.simulation.falls import test_cases
    from safefall.reporting.validation import near_case_falls
    cases = test_cases("forward")
    falls = near_case_falls(cases, 3, 0.01)
    assert [f.name for f in falls[:4]] == ["T0#0", "T0#1", "T0#2", "T_M-#0"] and len(falls) == 27
    assert all(f.jitter == 0.01 and f.tilt_deg == cases[i // 3].tilt_deg for i, f in enumerate(falls))
    with pytest.raises(ValueError, match="copies"):
        near_case_falls(cases, 0, 0.01)


def test_the_near_case_report_gives_each_case_its_share_of_head_hits(capsys, tmp_path):
    """`python -m safefall.reporting.validation DIR --near-cases N`: is a case's one outcome the controller's
    or the coin's? Locked joints hit the head in every forward case and in every copy of it."""
    import json
    from conftest import ROOT
    from safefall.reporting.validation import main
    main([str(ROOT / "controllers" / "forward"), "--near-cases", "2", "--hz", "100",
          "--json", str(tmp_path / "near.json")])
    out = capsys.readouterr().out
    assert out.startswith("forward: head-hit share over 2 jittered copies of each test case")
    table = json.loads((tmp_path / "near.json").read_text())["head_hit_share"]
    assert set(table["locked"]) == {"T0", "T_M-", "T_M+", "T_F-", "T_F+", "T_L", "T_R", "T_AS", "T_AB"}
    assert all(v == 1.0 for v in table["locked"].values())
    assert all(2 * v in (0.0, 1.0, 2.0) for v in table["policy"].values())  # 0, 1 or 2 of 2 copies


def test_the_validation_report_can_score_a_mixed_run_on_the_uniform_falls(capsys, tmp_path):
    """`--uniform`: a run trained and validated on fall mixes is scored on 4.1.2's uniform falls,
    the same falls a run without the mixes validates on, so the two rates compare."""
    import json
    import shutil

    from omegaconf import OmegaConf

    from conftest import ROOT
    from safefall.simulation.falls import MIX_FRACTIONS
    from safefall.reporting.validation import main
    reports = {}
    for name, share in (("uniform", 0.0), ("mixed", 1.0)):
        folder = tmp_path / name
        folder.mkdir()
        shutil.copy(ROOT / "controllers" / "forward" / "policy.pt", folder)
        cfg = OmegaConf.load(ROOT / "controllers" / "forward" / "config.yaml")
        for key in MIX_FRACTIONS:
            cfg.env.falls[key] = share
        OmegaConf.save(cfg, folder / "config.yaml")
        main([str(folder), "--falls", "2", "--uniform", "--json", str(tmp_path / f"{name}.json")])
        reports[name] = json.loads((tmp_path / f"{name}.json").read_text())
    assert reports["mixed"] == reports["uniform"]
    assert "validation falls" in capsys.readouterr().out


def test_the_validation_report_draws_unseen_falls_from_another_seed(capsys, tmp_path):
    """`--seed S`: falls that selected no checkpoint (no selection bias); the run's own seed gives
    the run's validation falls back."""
    import json
    from conftest import ROOT
    from safefall.reporting.validation import main
    folder = str(ROOT / "controllers" / "forward")
    tables = {}
    for seed in ("20240", "777"):
        main([folder, "--falls", "3", "--seed", seed, "--json", str(tmp_path / f"{seed}.json")])
        tables[seed] = json.loads((tmp_path / f"{seed}.json").read_text())
    main([folder, "--falls", "3", "--json", str(tmp_path / "own.json")])
    assert json.loads((tmp_path / "own.json").read_text()) == tables["20240"]
    assert set(tables["777"]["torso_waist_contact_rate"]) == {"policy", "locked"}
    assert (tables["20240"]["seed"], tables["777"]["seed"]) == (20240, 777)


@pytest.mark.parametrize("column,args,bad", [
    ("lock", ["--lock", "forward", "--lock-halfwidth", "180"], ["--lock", "sideways"]),
    ("route", ["--route", "forward=locked", "--route-halfwidth", "180"], ["--route", "sideways=locked"]),
])
def test_the_validation_report_adds_the_policy_with_falls_near_chosen_axes_handed_to_locked(capsys, tmp_path, column, args, bad):
    """`--lock AXES` (held locked from the start through the motors) and `--route AXIS=locked` (the
    locked baseline itself): a column for the policy as a fall state machine; handing every
    forward fall over gives locked's head hits (all of them), not the policy's, and the locked
    column stays plain locked. A direction outside the four is refused, naming them."""
    import json
    from conftest import ROOT
    from safefall.reporting.validation import main
    main([str(ROOT / "controllers" / "forward"), "--falls", "3", *args, "--json", str(tmp_path / "t.json")])
    assert column in capsys.readouterr().out
    rows = [r for r in json.loads((tmp_path / "t.json").read_text())["rows"] if r["falls"]]
    assert all(r[column] == r["locked"] == 1.0 for r in rows)
    assert sum(r["policy"] * r["falls"] for r in rows) < sum(r["falls"] for r in rows)  # measured: policy 1 of 3
    with pytest.raises(SystemExit, match=r"sideways.*valid choices"):
        main([str(ROOT / "controllers" / "forward"), "--falls", "3", *bad])


def test_a_validation_route_is_given_as_axis_target_pairs():
    from conftest import ROOT
    from safefall.reporting.validation import main
    with pytest.raises(SystemExit, match=r"AXIS=TARGET"):
        main([str(ROOT / "controllers" / "forward"), "--falls", "3", "--route", "left"])
    with pytest.raises(SystemExit, match=r"--route: .*right='mirror:no/such'.*mirror:<folder>"):
        main([str(ROOT / "controllers" / "forward"), "--falls", "3", "--route", "right=mirror:no/such"])


def test_with_mirror_average_the_policy_column_is_the_checkpoint_alone():
    """`--mirror-average` on a shipped folder that already acts averaged: the two columns are the
    checkpoint alone and its average, not the average twice."""
    from conftest import ROOT
    from omegaconf import OmegaConf
    from safefall.reporting.validation import _policy_and_locked
    folder = ROOT / "controllers" / "forward"
    cfg = OmegaConf.load(folder / "config.yaml")
    assert cfg.controller.mirror_average  # the folder's own choice is the average
    columns = dict(_policy_and_locked(cfg, folder, mirror_average=True))
    assert list(columns) == ["policy", "mirror_avg", "locked"]
    assert not columns["policy"].mirror_average and columns["mirror_avg"].mirror_average
    assert dict(_policy_and_locked(cfg, folder))["policy"].mirror_average  # without the flag: as the folder acts
