"""A controller's scorecard: every criterion the controllers are judged on, per run, in one table.

A reviewer reads a controller on all of these at once, across seeds, not on the nine cases alone:
the nine test cases at 1 kHz (head hits, the fastest head impact, torso/waist force against the
baseline's), the validation falls (the selected checkpoint's head-hit rate and the last one's:
learning that holds), the computed rubric E1-E6 averaged over the nine cases, and realism (the
largest excursion past a range end and the peak actuated joint speed, beside the baseline's, and
the peak speed while a motor drives its joint, held to the motor envelope's no-load speed).

It reads what a training run writes (``results.json`` with its baseline, ``curve.json``): a run
directory or a shipped controller folder. The bar of issue "Controllers v2" (the thesis's chapter
5, beaten) is checked where a direction has one (:data:`BARS`); ``*`` marks a miss, and a dagger a rubric mean
outside the bar below the thesis's own (:data:`THESIS_RUBRIC`).

``python -m safefall.reporting.scorecard RUN_DIR [RUN_DIR ...] [--markdown]``
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any, Sequence

import numpy as np
from omegaconf import OmegaConf

from safefall.config import load_run_config

from safefall.reporting.evaluate import summary
from safefall.reporting.tables import format_rows, run_label
from safefall.simulation.actuation import MotorConfig
from safefall.simulation.falls import DIRECTIONS

CRITERIA = ("E1", "E2", "E3", "E4", "E5", "E6")

#: The thesis's own rubric means over its nine cases (Tables 5.1 and 5.2, scored by eye).
THESIS_RUBRIC: dict[str, dict[str, float]] = {
    "forward": {"E1": 1.9, "E2": 2.6, "E3": 2.2, "E4": 2.6, "E5": 2.3, "E6": 1.8},
    "backward": {"E1": 2.7, "E2": 3.0, "E3": 3.0, "E4": 3.0, "E5": 2.0, "E6": 2.9},
}
#: The criteria the bar holds to the thesis's means. E1, E3 and E6 are outside it, but a reviewer
#: reads every criterion the thesis scored, so a mean below the thesis's there is marked too
#: (``below_thesis``, a dagger).
BAR_RUBRIC = ("E2", "E4", "E5")
#: Issue "Controllers v2"'s bar per direction: at most this many of the nine cases with a head hit,
#: every head impact below 3.5 m/s, no case above the baseline's torso/waist force, a validation
#: head-hit rate at most this (on 4.1.2's uniform falls), the rubric means of BAR_RUBRIC at least
#: the thesis's, at most 2 deg past a range end, the last checkpoint within 0.05 of the selected one,
#: and at most 60 minutes of training (WALL_CLOCK_BAR_MIN).
BARS: dict[str, dict[str, float]] = {
    d: {**counts, **{e: THESIS_RUBRIC[d][e] for e in BAR_RUBRIC}}
    for d, counts in {"forward": {"head_hits": 1, "validation": 0.10},
                      "backward": {"head_hits": 0, "validation": 0.05}}.items()
}
HEAD_VELOCITY_BAR_MPS = 3.5
OVERSHOOT_BAR_DEG = 2.0
HOLD_BAR = 0.05
#: "At most 60 minutes of wall-clock per controller on this 2-core machine" (issue "Controllers v2").
WALL_CLOCK_BAR_MIN = 60.0
#: "Peak actuated joint speed within the motor envelope": while a motor does positive work on its
#: joint, the joint may not be faster than the motor's no-load speed (the run's
#: ``env.motor.no_load_speed_radps``, 10 rad/s by default) by more than this fraction. Evaluation
#: runs one physics step per sample, so the speed is the one the envelope saw; the tolerance is a
#: margin for evaluations with ``task.substeps`` > 1, whose samples lie several physics steps apart.
DRIVEN_SPEED_TOLERANCE = 0.05


def _peak(cases: dict[str, Any], metric: str) -> float | None:
    """The largest ``metric`` over the cases (None where no case has it: results.json written
    before the metric existed)."""
    values = [c["rubric"]["metrics"][metric] for c in cases.values() if metric in c.get("rubric", {}).get("metrics", {})]
    return float(max(values)) if values else None


def _no_load_speed(folder: Path) -> float:
    """The motors' no-load speed of the run (``env.motor.no_load_speed_radps`` of the config.yaml
    beside results.json, on today's schema); the default motor's where the folder has no config."""
    path = folder / "config.yaml"
    value = OmegaConf.select(load_run_config(path), "env.motor.no_load_speed_radps") if path.is_file() else None
    return float(MotorConfig().no_load_speed_radps if value is None else value)


def _card(run: str, direction: str, controller: str, cases: dict[str, Any], base: dict[str, Any],
          no_load_speed: float) -> dict[str, Any]:
    """A scorecard from test cases alone; the validation and training fields are filled by the caller."""
    force = lambda c: c["categories"]["torso_waist"]["max_force_N"]  # noqa: E731
    counts = summary(cases)
    return {
        "run": run, "direction": direction, "controller": controller,
        "head_hits": counts["head_hits"], "cases": counts["cases"],
        "max_head_impact_velocity_mps": counts["max_head_impact_velocity_mps"],
        "torso_waist_above_baseline": sum(force(c) > force(base[n]) for n, c in cases.items() if n in base) if base else None,
        "rubric": {e: float(np.mean([c["rubric"][e] for c in cases.values()])) for e in CRITERIA}
        if cases and all("rubric" in c for c in cases.values()) else None,
        "max_overshoot_deg": _peak(cases, "e5_max_overshoot_deg"),
        "peak_joint_speed_radps": _peak(cases, "e5_peak_speed_radps"),
        "baseline_peak_joint_speed_radps": _peak(base, "e5_peak_speed_radps") if base else None,
        "driven_peak_speed_radps": _peak(cases, "e5_driven_peak_speed_radps"),
        "no_load_speed_radps": no_load_speed,
        "validation_selected": None, "validation_last": None, "selected_steps": None, "steps": None,
        "wall_clock_min": None,
    }


def scorecard(folder: str | Path) -> dict[str, Any]:
    """Every criterion of one run (or controller folder), with ``misses``: the bar's criteria it fails.

    A ``direction=any`` run (36 cases, ``forward_T0`` ... ``right_T_AB``) also gets ``by_direction``:
    one card per direction from that direction's nine cases, held to that direction's bar (issue
    18: "the same rubric and realism limits" as the directional controllers')."""
    folder = Path(folder)
    results_path = folder / "results.json"
    if not results_path.is_file():
        raise FileNotFoundError(f"{folder}: no results.json (a training run or task=evaluate writes one)")
    r = json.loads(results_path.read_text())
    cases, base = r["cases"], (r.get("baseline") or {}).get("cases", {})
    card = _card(str(folder), r["direction"], r["controller"], cases, base, _no_load_speed(folder))
    card["mirror_average"] = bool(r.get("mirror_average", False))  # the cases' commands
    config = folder / "config.yaml"  # train.mirror_average: curve.json's validations were mirror-averaged too
    card["selected_mirror_average"] = bool(config.is_file() and load_run_config(config).train.get("mirror_average"))
    card["rest_hold"] = bool(r.get("rest_hold", False))  # the cases ran with the motors holding still after rest
    train = r.get("train") or {}
    curve_path = folder / "curve.json"
    curve = json.loads(curve_path.read_text()) if curve_path.is_file() else {}
    last = (curve.get("curve") or [{}])[-1]
    if curve:
        card["validation_last"] = last.get("validation_head_hit_rate")
        sel = curve.get("selected") or train.get("selected") or {}
        card["validation_selected"], card["selected_steps"] = sel.get("validation_head_hit_rate"), sel.get("env_steps")
    # the training record; a shipped folder re-evaluated by task=evaluate has none, and then the
    # curve's last validation, which the run makes as it stops, gives its steps and minutes
    steps, seconds = (train.get("steps"), train.get("wall_clock_s")) if train else (last.get("env_steps"), last.get("wall_clock_s"))
    card["steps"], card["wall_clock_min"] = steps, (seconds or 0) / 60 or None
    card["misses"] = misses(card)
    card["below_thesis"] = below_thesis(card)
    if r["direction"] == "any":
        card["by_direction"] = {}
        for d in DIRECTIONS:
            own = {n: c for n, c in cases.items() if n.startswith(f"{d}_")}
            if own:
                sub = _card(str(folder), d, r["controller"], own, {n: c for n, c in base.items() if n in own},
                            card["no_load_speed_radps"])
                sub["part"] = d
                sub["misses"] = misses(sub)
                sub["below_thesis"] = below_thesis(sub)
                card["by_direction"][d] = sub
    return card


def misses(card: dict[str, Any]) -> list[str]:
    """The bar's criteria a scorecard fails (empty where its direction has no bar, or all hold)."""
    bar = BARS.get(card["direction"])
    if bar is None:
        return []
    out = []
    if card["head_hits"] > bar["head_hits"]:
        out.append("head_hits")
    v = card["max_head_impact_velocity_mps"]
    if v is not None and v >= HEAD_VELOCITY_BAR_MPS:
        out.append("max_head_impact_velocity_mps")
    if card["torso_waist_above_baseline"]:
        out.append("torso_waist_above_baseline")
    if card["validation_selected"] is not None and card["validation_selected"] > bar["validation"]:
        out.append("validation_selected")
    if card["validation_last"] is not None and card["validation_selected"] is not None \
            and card["validation_last"] > card["validation_selected"] + HOLD_BAR:
        out.append("validation_last")
    for e in BAR_RUBRIC:
        if card["rubric"] is not None and card["rubric"][e] < bar[e] - 1e-9:
            out.append(e)
    if card["max_overshoot_deg"] is not None and card["max_overshoot_deg"] > OVERSHOOT_BAR_DEG:
        out.append("max_overshoot_deg")
    driven = card.get("driven_peak_speed_radps")
    if driven is not None and driven > card["no_load_speed_radps"] * (1.0 + DRIVEN_SPEED_TOLERANCE):
        out.append("driven_peak_speed_radps")
    if card.get("wall_clock_min") is not None and card["wall_clock_min"] > WALL_CLOCK_BAR_MIN:
        out.append("wall_clock_min")
    return out


def below_thesis(card: dict[str, Any]) -> list[str]:
    """The rubric criteria outside the bar (E1, E3, E6) whose nine-case mean is below the thesis's
    (:data:`THESIS_RUBRIC`): not a miss of issue 17's bar, but what a reviewer comparing with
    chapter 5 would see (a controller that stops shaking by letting the head come lower reads
    E3 below the thesis's 3.0 backward)."""
    thesis = THESIS_RUBRIC.get(card["direction"])
    if thesis is None or card["rubric"] is None:
        return []
    return [e for e in CRITERIA if e not in BAR_RUBRIC and card["rubric"][e] < thesis[e] - 1e-9]


def format_scorecards(cards: list[dict[str, Any]], markdown: bool = False) -> str:
    """One row per run; ``*`` after a value that misses the bar."""
    f = lambda x, fmt: "-" if x is None else fmt.format(x)  # noqa: E731
    header = ["run", "dir", "head hits", "max head v", "torso/waist > base", "val. selected (steps)", "val. last",
              *CRITERIA, "overshoot deg", "peak speed (base) rad/s", "driven speed rad/s", "steps", "min"]
    rows = []
    for c in [row for card in cards for row in (card, *card.get("by_direction", {}).values())]:
        m, low = set(c["misses"]), set(c.get("below_thesis", ()))
        star = lambda key: "*" if key in m else "\u2020" if key in low else ""  # noqa: E731
        rub = c["rubric"] or {}
        rows.append([
            run_label(Path(c["run"])) + (f" [{c['part']}]" if "part" in c else "") + _controller_label(c),
            c["direction"], f"{c['head_hits']}/{c['cases']}{star('head_hits')}",
            f(c["max_head_impact_velocity_mps"], "{:.2f}") + star("max_head_impact_velocity_mps"),
            f(c["torso_waist_above_baseline"], "{}") + star("torso_waist_above_baseline"),
            f(c["validation_selected"], "{:.3f}") + star("validation_selected") + f" ({f(c['selected_steps'], '{:,}')})",
            f(c["validation_last"], "{:.3f}") + star("validation_last"),
            *[f(rub.get(e), "{:.2f}") + star(e) for e in CRITERIA],
            f(c["max_overshoot_deg"], "{:.1f}") + star("max_overshoot_deg"),
            f"{f(c['peak_joint_speed_radps'], '{:.1f}')} ({f(c['baseline_peak_joint_speed_radps'], '{:.1f}')})",
            f(c.get("driven_peak_speed_radps"), "{:.1f}") + star("driven_peak_speed_radps"),
            f(c["steps"], "{:,}"), f(c["wall_clock_min"], "{:.0f}") + star("wall_clock_min"),
        ])
    foot = ("* misses issue 17's bar (safefall.reporting.scorecard.BARS; an `any` run is held to it per direction, on that direction's nine cases); validation rates are on each run's "
            "own validation falls (4.1.2's uniform ones unless the run mixed its falls); \u2020 below the thesis's own mean "
            "(Tables 5.1 and 5.2; scorecard.THESIS_RUBRIC) on a criterion outside the bar")
    if any(c.get("mirror_average") and not c.get("selected_mirror_average") for c in cards):
        foot += ("; (mirror avg): the cases were run mirror-averaged (controller.mirror_average), the validation "
                 "rates by the policy alone, as training selected it")
    if any(c.get("selected_mirror_average") for c in cards):
        foot += ("; (mirror avg throughout): the validation falls that selected the checkpoint were run "
                 "mirror-averaged too (train.mirror_average), and so were the cases")
    if any(c.get("rest_hold") for c in cards):
        foot += ("; (rest hold): the cases were run with the motors holding still once the fall was over "
                 "(controller.rest_hold), which training did not use unless its env.rest_hold says so")
    return format_rows(header, rows, foot, markdown)


def _controller_label(card: dict[str, Any]) -> str:
    held = " (rest hold)" if card.get("rest_hold") else ""
    if card.get("selected_mirror_average"):
        return " (mirror avg throughout)" + held
    return (" (mirror avg)" if card.get("mirror_average") else "") + held


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m safefall.reporting.scorecard", description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", type=Path, nargs="+", help="training run directories or controller folders")
    parser.add_argument("--markdown", action="store_true")
    parser.add_argument("--json", type=Path, default=None, help="also write the scorecards here")
    args = parser.parse_args(argv)
    try:
        cards = [scorecard(p) for p in args.runs]
    except FileNotFoundError as err:
        parser.error(str(err))
    print(format_scorecards(cards, markdown=args.markdown))
    if args.json:
        from safefall.checkpoint import write_json_atomic

        write_json_atomic(args.json, cards)


if __name__ == "__main__":
    main()
