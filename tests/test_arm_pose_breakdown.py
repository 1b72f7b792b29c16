"""Validation head hits by arm pose: the arms are what catches a forward fall's torso."""

import pytest

from safefall.simulation.falls import arm_pose, test_cases
from safefall.simulation.falls import FallsConfig
from safefall.reporting.validation import arms_back, format_by_arms, head_hits_by_arms

CASES = {c.name: c for c in test_cases("forward", FallsConfig())}


def test_arms_back_puts_T_AB_at_the_back_end_and_T0_in_the_middle():
    assert arms_back(CASES["T_AB"]) == pytest.approx(1.0)
    assert arms_back(CASES["T0"]) == pytest.approx(0.5)


def test_arms_at_the_sides_point_further_back_than_mid():
    assert 0.5 < arms_back(CASES["T_AS"]) < 1.0


def test_head_hits_are_binned_by_arms_back_per_controller():
    falls = [CASES["T0"], CASES["T_AS"], CASES["T_AB"]]
    rows = head_hits_by_arms(falls, {"policy": [False, True, True], "locked": [True, True, True]},
                             edges=(0.0, 0.75, 1.0))
    assert [r["falls"] for r in rows] == [2, 1]
    assert rows[0]["policy"] == 0.5 and rows[1]["policy"] == 1.0 and rows[0]["locked"] == 1.0


def test_an_empty_bin_has_no_rate_and_prints_a_dash():
    rows = head_hits_by_arms([CASES["T0"]], {"policy": [True]}, edges=(0.0, 0.25, 1.0))
    assert rows[0]["policy"] is None and rows[0]["falls"] == 0
    assert "-" in format_by_arms(rows).splitlines()[1]
