"""Fall scenarios: the initial state of a fall (section 4.1.2), the training sampler, the nine
test cases of section 4.2, and user falls from a YAML/JSON file.

A :class:`FallSpec` is the task half of an episode's initial state. Angles are in degrees where a
human writes them (direction, tilt, arm pose); the environment converts. The fall *direction* is
the angle in the horizontal plane from the pilot's forward axis (+x), counter-clockwise seen from
above, so +90 deg falls to the pilot's left. Forward falls are 0 +- 15 deg, backward 180 +- 15 deg
(the thesis's two), left 90 +- 15 and right 270 +- 15 deg (its chapter 7's sideways falls), and
``any`` draws the direction uniformly over the full circle.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Iterable, Mapping, Protocol

import numpy as np
import yaml

from safefall.simulation.model import COCONTRACTED_JOINTS, joint_ranges_deg

#: Fall axis per direction with its own axis: section 4.1.2's two (item 1) and the sideways two of
#: chapter 7's future work, in counter-clockwise order seen from above.
DIRECTIONS: dict[str, float] = {"forward": 0.0, "left": 90.0, "backward": 180.0, "right": 270.0}


def degrees_off(direction_deg: float, axis_deg: float) -> float:
    """How far ``direction_deg`` lies from ``axis_deg`` around the circle, in [0, 180] deg."""
    return abs((direction_deg - axis_deg + 180.0) % 360.0 - 180.0)


def nearest_axis(direction_deg: float, axes: Iterable[str], halfwidth_deg: float) -> str | None:
    """The axis of ``axes`` (names in ``DIRECTIONS``) nearest ``direction_deg``, if it lies within
    ``halfwidth_deg`` of it; None otherwise, and for a fall with no direction (nan): which sector of
    a fall state machine (``env.lock_directions``, ``controller.route``) a sensed fall falls in."""
    axes = list(axes)
    if not axes or not math.isfinite(direction_deg):
        return None
    axis = min(axes, key=lambda a: degrees_off(direction_deg, DIRECTIONS[a]))
    return axis if degrees_off(direction_deg, DIRECTIONS[axis]) <= halfwidth_deg else None


#: The direction whose training falls cover the full circle (one policy for every direction).
ANY = "any"
#: Every valid ``direction``: the four axes and ``any``.
DIRECTION_CHOICES: tuple[str, ...] = (*DIRECTIONS, ANY)
#: Names of the nine test cases, in the order of the thesis's figures (section 4.2).
TEST_CASE_NAMES: tuple[str, ...] = ("T0", "T_M-", "T_M+", "T_F-", "T_F+", "T_L", "T_R", "T_AS", "T_AB")
ARM_POSES: tuple[str, ...] = ("mid", "side", "back")


@dataclass
class FallsConfig:
    """``env.falls``: the training distribution of section 4.1.2 (items 1-4) and the shares of
    falls drawn off it; test cases use its ends and middles. Hydra's structured config and the
    sampler's input in one."""

    direction_halfwidth_deg: float = 15.0  # fall direction = axis +- this (4.1.2, item 1)
    tilt_deg: list[float] = field(default_factory=lambda: [5.0, 15.0])  # initial rotation toward the ground
    velocity_mps: list[float] = field(default_factory=lambda: [0.3, 0.5])  # initial speed along the fall direction
    angular_velocity_radps: list[float] = field(default_factory=lambda: [0.6, 1.0])  # rotation toward the fall
    mass_kg: list[float] = field(default_factory=lambda: [70.0, 90.0])  # total mass range (T_M-/T_M+ ends)
    jitter: float = 0.01  # uniform noise on every initial position/velocity of training falls (reference-facts)
    pelvis_height_m: float = 0.87  # pelvis height is this times cos(0.75 * tilt) (reference-facts)
    arms_back_fraction: float = 0.0  # share of training/validation falls with both arms in the back half of shoulder2 (not in 4.1.2)
    strength_diagonal_fraction: float = 0.0  # share of training/validation falls with tilt, speed, angular speed at one quantile (not in 4.1.2)
    named_arms_fraction: float = 0.0  # share of training/validation falls with the arms near T0's, T_AS's or T_AB's pose (not in 4.1.2)
    named_arms_jitter_deg: float = 10.0  # those falls move every upper-body joint by U(-this, this) deg
    strength_curriculum_steps: int = 0  # not in 4.1.2: a curriculum over fall strength, the top of the tilt, speed and angular-speed ranges rising linearly from strength_curriculum_start of their width to all of it over this many training steps (validation falls keep the full ranges); 0 = off
    strength_curriculum_start: float = 0.25  # the share of each strength range's width the curriculum's first falls draw from (its bottom end up)


#: The ``FallsConfig`` shares of training and validation falls drawn off 4.1.2's uniform ranges (all 0 by default).
MIX_FRACTIONS = ("arms_back_fraction", "strength_diagonal_fraction", "named_arms_fraction")
#: The ``FallsConfig`` keys of the strength curriculum, which only the training sampler follows.
CURRICULUM_KEYS = ("strength_curriculum_steps", "strength_curriculum_start")


@dataclass(frozen=True)
class FallSpec:
    """One fall's initial state.

    ``arms`` maps each co-contracted joint (abdomen, shoulders, elbows) to its initial angle in
    degrees; that angle is also its spring reference for the whole fall (section 4.1.2, item 3).
    ``jitter`` is the amplitude of the uniform noise the environment adds to every initial
    position and velocity (0 for test cases).
    """

    name: str
    direction_deg: float
    tilt_deg: float
    velocity_mps: float
    angular_velocity_radps: float
    mass_kg: float
    arms: Mapping[str, float] = field(default_factory=dict)
    jitter: float = 0.0

    def __post_init__(self) -> None:
        if not 0.0 <= self.tilt_deg < 90.0:
            raise ValueError(f"fall {self.name!r}: tilt_deg must be in [0, 90), got {self.tilt_deg}")
        if self.mass_kg <= 0:
            raise ValueError(f"fall {self.name!r}: mass_kg must be positive, got {self.mass_kg}")
        if self.jitter < 0:
            raise ValueError(f"fall {self.name!r}: jitter must be >= 0, got {self.jitter}")
        unknown = set(self.arms) - set(COCONTRACTED_JOINTS)
        if unknown:
            raise ValueError(f"fall {self.name!r}: arms names unknown joints {sorted(unknown)}; "
                             f"valid: {list(COCONTRACTED_JOINTS)}")

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "direction_deg": self.direction_deg, "tilt_deg": self.tilt_deg,
                "velocity_mps": self.velocity_mps, "angular_velocity_radps": self.angular_velocity_radps,
                "mass_kg": self.mass_kg, "arms": dict(self.arms), "jitter": self.jitter}


def check_direction(direction: str) -> str:
    """``direction`` if it is one of :data:`DIRECTION_CHOICES`; else a ValueError naming them."""
    if direction not in DIRECTION_CHOICES:
        raise ValueError(f"unknown direction {direction!r}; valid choices: {list(DIRECTION_CHOICES)}")
    return direction


def direction_axis(direction: str) -> float:
    """The fall axis of a direction (deg); ``any`` has none and reads 0 (forward), the origin its
    off-axis tables are measured from."""
    return DIRECTIONS.get(check_direction(direction), 0.0)


def direction_halfwidth(direction: str, ranges: FallsConfig) -> float:
    """How far training falls of ``direction`` turn from its axis (deg): ``ranges``' half-width, or
    the whole circle (180) for ``any``."""
    return 180.0 if check_direction(direction) == ANY else float(ranges.direction_halfwidth_deg)


def arm_pose(pose: str) -> dict[str, float]:
    """Upper-body joint angles (deg) of a named pose: ``mid`` (T0: middle of every range),
    ``side`` (T_AS, arms at the sides) or ``back`` (T_AB, arms aimed backwards); reference-facts."""
    ranges = joint_ranges_deg(COCONTRACTED_JOINTS)
    mid = {j: 0.5 * (lo + hi) for j, (lo, hi) in ranges.items()}
    if pose == "mid":
        return mid
    if pose == "side":
        arms = {"shoulder1_right": 50.0, "shoulder2_right": -30.0, "shoulder1_left": -50.0, "shoulder2_left": 30.0}
    elif pose == "back":
        arms = {"shoulder1_right": -85.0, "shoulder2_right": -85.0, "shoulder1_left": 85.0, "shoulder2_left": 85.0}
    else:
        raise ValueError(f"unknown arm pose {pose!r}; valid choices: {list(ARM_POSES)} or a mapping joint -> degrees")
    return {**mid, **arms, "elbow_right": -90.0, "elbow_left": -90.0}


def shoulder_back_halves() -> dict[str, tuple[float, float]]:
    """Each shoulder2 range from its middle to its backward end (deg): the right arm points back
    at the low end of its range, the left at the high end (T_AB's -85 / +85 deg, reference-facts).
    The one place that says which way is "back", for the sampler and ``arms_back`` alike."""
    ranges = joint_ranges_deg(("shoulder2_right", "shoulder2_left"))
    (r_lo, r_hi), (l_lo, l_hi) = ranges["shoulder2_right"], ranges["shoulder2_left"]
    return {"shoulder2_right": (0.5 * (r_lo + r_hi), r_lo), "shoulder2_left": (0.5 * (l_lo + l_hi), l_hi)}


def test_cases(direction: str, ranges: FallsConfig | None = None) -> list[FallSpec]:
    """The nine test cases of section 4.2 for a direction; each changes one feature of T0.

    T0 is the middle of every training range at 80 kg. T_L / T_R turn the fall direction by the
    full half-width:

    * forward and backward (the thesis's): toward the pilot's left / right, i.e. counter-clockwise
      / clockwise seen from above for a forward fall, and 180 - 15 / 180 + 15 deg for a backward one;
    * left and right (sideways, not in the thesis): the pilot's left or right *is* the fall
      direction, so T_L / T_R keep forward's sense of rotation, counter-clockwise / clockwise seen
      from above: left 105 / 75 deg (toward the back / front), right 285 / 255 (front / back).

    The arm poses carry over unchanged: T_AS's and T_AB's are joint angles in the body frame, so in
    a sideways fall "arms back" still points the arms behind the pilot, not toward the ground.

    ``any`` returns the four directions' cases together (36), named ``"<direction>_<case>"``
    (``"left_T_AS"``); the others keep the thesis's names (``"T0"`` ... ``"T_AB"``).
    """
    if check_direction(direction) == ANY:
        return [replace(case, name=f"{d}_{case.name}") for d in DIRECTIONS for case in test_cases(d, ranges)]
    axis = direction_axis(direction)
    ranges = ranges or FallsConfig()
    mid = lambda r: 0.5 * (r[0] + r[1])  # noqa: E731
    t0 = FallSpec("T0", axis, mid(ranges.tilt_deg), mid(ranges.velocity_mps),
                  mid(ranges.angular_velocity_radps), mid(ranges.mass_kg), arm_pose("mid"))
    # the pilot's left is +y; a backward fall reaches it by turning clockwise from 180 deg
    left = -ranges.direction_halfwidth_deg if direction == "backward" else ranges.direction_halfwidth_deg
    soft = dict(tilt_deg=ranges.tilt_deg[0], velocity_mps=ranges.velocity_mps[0],
                angular_velocity_radps=ranges.angular_velocity_radps[0])
    hard = dict(tilt_deg=ranges.tilt_deg[1], velocity_mps=ranges.velocity_mps[1],
                angular_velocity_radps=ranges.angular_velocity_radps[1])
    return [
        t0,
        replace(t0, name="T_M-", mass_kg=ranges.mass_kg[0]),
        replace(t0, name="T_M+", mass_kg=ranges.mass_kg[1]),
        replace(t0, name="T_F-", **soft),
        replace(t0, name="T_F+", **hard),
        replace(t0, name="T_L", direction_deg=axis + left),
        replace(t0, name="T_R", direction_deg=axis - left),
        replace(t0, name="T_AS", arms=arm_pose("side")),
        replace(t0, name="T_AB", arms=arm_pose("back")),
    ]


class FallSource(Protocol):
    """Where an environment takes the fall of each episode from."""

    def sample(self, rng: np.random.Generator, count: int, slots: np.ndarray) -> list[FallSpec]:
        """``count`` falls for the batch slots ``slots`` (env indices being reset)."""


class FallSampler:
    """Training falls of one direction (section 4.1.2): uniform over every range, seeded by the
    generator the environment passes in, so a seed reproduces the sequence of falls. For ``any``
    the direction is uniform over the full circle (-180 to 180 deg) and the other ranges are 4.1.2's.

    The total mass (item 4) is drawn uniformly from its range (``randomise_mass``; the middle of
    it otherwise) and travels with the FallSpec, which the env applies at reset.

    Three deviations from the uniform 4.1.2 distribution, each off (0) by default and drawn only
    when on, so the default keeps every seed's sequence of falls:

    * ``arms_back_fraction``: that share of falls draws both shoulder2 angles from the backward
      half of their range (arms pointing behind the body, where T_AS and T_AB sit).
    * ``strength_diagonal_fraction``: that share of falls draws one quantile u ~ U(0, 1) and puts
      tilt, speed and angular speed all at u of their ranges: a fall's *strength*, as T_F- / T_F+
      (4.2) and the generalisation sweep vary the three together. Uniform draws reach T_F+'s corner
      (all three in their top tenth) once in a thousand falls.
    * ``named_arms_fraction``: that share of falls starts the upper body near one of the named
      poses (``mid``, ``side``, ``back``: T0's, T_AS's and T_AB's arms, one of the three at random),
      every co-contracted joint moved by U(-j, j) degrees, j = ``named_arms_jitter_deg``, within
      its range. Uniform draws over nine joints almost never come near a named pose.

    And one over training time, ``strength_curriculum_steps`` (the issue's "a curriculum over fall
    strength"): the training loop reports its environment steps to :meth:`set_progress`, and until
    then tilt, speed and angular speed are drawn from the bottom ``strength_share`` of their ranges,
    rising linearly from ``strength_curriculum_start`` to 1. The weaker falls come first, so the
    policy learns to land a fall it can save before the strongest of 4.1.2, where the forward
    controllers still hit the head with the arms at the side or behind (the sweep's strengths 5-7).
    A sampler nobody reports progress to (validation, the probe, the reports) draws the full ranges.
    """

    def __init__(self, direction: str, falls: FallsConfig | None = None, randomise_mass: bool = True):
        falls = falls or FallsConfig()
        for name in MIX_FRACTIONS:
            if not 0.0 <= getattr(falls, name) <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {getattr(falls, name)}")
        if falls.named_arms_jitter_deg < 0:
            raise ValueError(f"named_arms_jitter_deg must be >= 0, got {falls.named_arms_jitter_deg}")
        self.direction = direction
        self.axis_deg = direction_axis(direction)
        self.halfwidth_deg = direction_halfwidth(direction, falls)
        self.ranges = falls
        self.randomise_mass = bool(randomise_mass)
        self.arms_back_fraction = float(falls.arms_back_fraction)
        self.strength_diagonal_fraction = float(falls.strength_diagonal_fraction)
        self.named_arms_fraction = float(falls.named_arms_fraction)
        self.named_arms_jitter_deg = float(falls.named_arms_jitter_deg)
        self._named_poses = [arm_pose(p) for p in ARM_POSES]
        self._arm_ranges = joint_ranges_deg(COCONTRACTED_JOINTS)
        self._back_ranges = {j: (min(mid, back), max(mid, back)) for j, (mid, back) in shoulder_back_halves().items()}
        self.curriculum_steps = int(falls.strength_curriculum_steps)
        self.curriculum_start = float(falls.strength_curriculum_start)
        if self.curriculum_steps < 0 or not 0.0 < self.curriculum_start <= 1.0:
            raise ValueError(f"strength_curriculum_steps must be >= 0 (0 = off) and strength_curriculum_start in (0, 1], "
                             f"got {self.curriculum_steps} and {self.curriculum_start}")
        self.strength_share = 1.0  # of each strength range's width, from its bottom end (set_progress)

    def set_progress(self, steps: int) -> float:
        """Training has taken ``steps`` environment steps: set (and return) the share of the strength
        ranges the next falls draw from (1 once the curriculum is over, or without one)."""
        if self.curriculum_steps > 0:
            done = min(1.0, max(0.0, steps / self.curriculum_steps))
            self.strength_share = self.curriculum_start + (1.0 - self.curriculum_start) * done
        return self.strength_share

    def sample(self, rng: np.random.Generator, count: int, slots: np.ndarray | None = None) -> list[FallSpec]:
        r = self.ranges
        out = []
        for _ in range(count):
            arms = {j: float(rng.uniform(lo, hi)) for j, (lo, hi) in self._arm_ranges.items()}
            # draw only when enabled, so that the default keeps every seed's sequence of falls
            if self.arms_back_fraction > 0.0 and rng.random() < self.arms_back_fraction:
                arms.update({j: float(rng.uniform(lo, hi)) for j, (lo, hi) in self._back_ranges.items()})
            direction = float(self.axis_deg + rng.uniform(-self.halfwidth_deg, self.halfwidth_deg))
            share = self.strength_share  # 1 draws as 4.1.2 (and as every seed did before the curriculum)
            strength = [float(rng.uniform(lo, lo + share * (hi - lo)) if share < 1.0 else rng.uniform(lo, hi))
                        for lo, hi in (r.tilt_deg, r.velocity_mps, r.angular_velocity_radps)]
            if self.strength_diagonal_fraction > 0.0 and rng.random() < self.strength_diagonal_fraction:
                u = float(rng.random())
                strength = [lo + u * share * (hi - lo) for lo, hi in (r.tilt_deg, r.velocity_mps, r.angular_velocity_radps)]
            if self.named_arms_fraction > 0.0 and rng.random() < self.named_arms_fraction:
                pose = self._named_poses[int(rng.integers(len(self._named_poses)))]
                j = self.named_arms_jitter_deg
                arms = {name: float(np.clip(pose[name] + rng.uniform(-j, j), lo, hi))
                        for name, (lo, hi) in self._arm_ranges.items()}
            mass = float(rng.uniform(*r.mass_kg)) if self.randomise_mass else 0.5 * (r.mass_kg[0] + r.mass_kg[1])
            out.append(FallSpec(
                name=f"{self.direction}_train",
                direction_deg=direction,
                tilt_deg=strength[0],
                velocity_mps=strength[1],
                angular_velocity_radps=strength[2],
                mass_kg=mass,
                arms=arms,
                jitter=r.jitter,
            ))
        return out


class FixedFalls:
    """A fixed list of falls, one per batch slot (test cases, user files, sweeps)."""

    def __init__(self, falls: list[FallSpec]):
        if not falls:
            raise ValueError("FixedFalls needs at least one fall")
        self.falls = list(falls)

    def sample(self, rng: np.random.Generator, count: int, slots: np.ndarray) -> list[FallSpec]:
        return [self.falls[int(s) % len(self.falls)] for s in slots]


# ---- user falls from a file ------------------------------------------------------------------
_REQUIRED = ("name", "direction_deg", "tilt_deg", "velocity_mps", "angular_velocity_radps", "mass_kg", "arms")


class FallFileError(ValueError):
    """A fall file could not be read; the message names the entry and the key."""


def load_falls(path: str | Path) -> list[FallSpec]:
    """Read user falls from YAML or JSON: a list of entries (or ``{falls: [...]}``) with keys
    ``name, direction_deg, tilt_deg, velocity_mps, angular_velocity_radps, mass_kg, arms``;
    ``arms`` is ``mid``, ``side``, ``back`` or a mapping joint name -> degrees (joints not named
    keep the middle of their range)."""
    path = Path(path)
    if not path.is_file():
        raise FallFileError(f"fall file not found: {path}")
    text = path.read_text()
    try:
        data = json.loads(text) if path.suffix == ".json" else yaml.safe_load(text)
    except (json.JSONDecodeError, yaml.YAMLError) as err:
        raise FallFileError(f"{path}: not valid {'JSON' if path.suffix == '.json' else 'YAML'}: {err}") from None
    if isinstance(data, dict) and "falls" in data:
        data = data["falls"]
    if not isinstance(data, list) or not data:
        raise FallFileError(f"{path}: expected a non-empty list of falls (or a mapping with key 'falls')")
    falls = [_parse_entry(path, i, entry) for i, entry in enumerate(data)]
    names = [f.name for f in falls]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise FallFileError(f"{path}: fall names must be unique; repeated: {dup}")
    return falls


def _parse_entry(path: Path, index: int, entry: Any) -> FallSpec:
    where = f"{path}: entry {index}"
    if not isinstance(entry, dict):
        raise FallFileError(f"{where}: expected a mapping with keys {list(_REQUIRED)}, got {type(entry).__name__}")
    if "name" in entry:
        where += f" ({entry['name']!r})"
    missing = [k for k in _REQUIRED if k not in entry]
    if missing:
        raise FallFileError(f"{where}: missing key {missing[0]!r} (required: {list(_REQUIRED)})")
    extra = sorted(set(entry) - set(_REQUIRED))
    if extra:
        raise FallFileError(f"{where}: unknown key {extra[0]!r} (valid: {list(_REQUIRED)})")
    values: dict[str, float] = {}
    for key in _REQUIRED[1:-1]:
        v = entry[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
            raise FallFileError(f"{where}: key {key!r} must be a finite number, got {v!r}")
        values[key] = float(v)
    limits = {"tilt_deg": (0.0, 90.0), "velocity_mps": (0.0, 10.0), "angular_velocity_radps": (0.0, 20.0),
              "mass_kg": (20.0, 200.0)}
    for key, (lo, hi) in limits.items():
        if not lo <= values[key] < hi:
            raise FallFileError(f"{where}: key {key!r} = {values[key]} is outside [{lo}, {hi})")
    arms_raw = entry["arms"]
    if isinstance(arms_raw, str):
        try:
            arms = arm_pose(arms_raw)
        except ValueError as err:
            raise FallFileError(f"{where}: key 'arms': {err}") from None
    elif isinstance(arms_raw, dict):
        ranges = joint_ranges_deg(COCONTRACTED_JOINTS)
        arms = arm_pose("mid")
        for joint, deg in arms_raw.items():
            if joint not in ranges:
                raise FallFileError(f"{where}: key 'arms': unknown joint {joint!r}; valid: {list(COCONTRACTED_JOINTS)}")
            if isinstance(deg, bool) or not isinstance(deg, (int, float)):
                raise FallFileError(f"{where}: key 'arms': {joint} must be a number of degrees, got {deg!r}")
            lo, hi = ranges[joint]
            if not lo - 1e-9 <= deg <= hi + 1e-9:
                raise FallFileError(f"{where}: key 'arms': {joint} = {deg} deg is outside its range [{lo:g}, {hi:g}]")
            arms[joint] = float(deg)
    else:
        raise FallFileError(f"{where}: key 'arms' must be one of {list(ARM_POSES)} or a mapping joint -> degrees")
    return FallSpec(name=str(entry["name"]), arms=arms, **values)


test_cases.__test__ = False  # a library function, not a pytest test
