"""Evaluate a controller on the nine test cases (section 4.2) or on falls from a file.

All falls run together as one batched env at the test rate (1 kHz, 1 ms physics step). The
result is the ``results.json`` of the run directory:

    {"controller", "direction", "control_hz", "seed",
     "cases": {"T0": {"head_hit", "bodies": {part: {"hit", "max_force_N", "impact_velocity_mps",
                                                    "first_contact_s"}; head also "hic15",
                                                    "peak_acceleration_g"},
                      "categories": {category: {same keys}}, "fall": {FallSpec}}, ...},
     "summary": {"head_hits", "max_head_impact_velocity_mps", "cases"}}
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
import torch
from omegaconf import OmegaConf
from tensordict import TensorDictBase
from torchrl.envs import ExplorationType, set_exploration_type
from torchrl.envs.utils import step_mdp

from safefall.config import BASELINES, CONTROLLERS, as_dataclass, load_run_config
from safefall.learning.factory import make_environment, zero_policy
from safefall.simulation.env import LOCK_HALFWIDTH_DEG, policy_observation_keys
from safefall.simulation.falls import FallsConfig, FallSpec, FixedFalls, arm_pose, load_falls, nearest_axis, test_cases
from safefall.simulation.impacts import summarise
from safefall.simulation.model import ACTUATED_JOINTS, HOLD_DAMPING, HOLD_STIFFNESS, PART_NAMES, default_humanoid
from safefall.simulation.reward import TERMS
from safefall.reporting.rubric import RubricConfig, score_case


Policy = Callable[[TensorDictBase], TensorDictBase]
#: ``controller.route_halfwidth_deg``'s default: four 90-deg sectors about the four fall axes.
ROUTE_HALFWIDTH_DEG = 45.0


@dataclass
class Controller:
    """What drives the exoskeleton joints: an env actuation mode and a policy on its observations.

    ``env_cfg``, when set, is the environment configuration the controller was trained with
    (a shipped policy is evaluated in the env it learned in, whatever the caller's defaults).
    ``env_overrides`` are env keys the controller fixes whatever env it runs in (freed joints
    have no hold residual, even beside a run trained with one). ``mirror_average``: see
    ``policy_controller``."""

    name: str
    actuation: str  # "motors" or "locked" (FallEnv)
    policy: Policy
    stiffness: float = HOLD_STIFFNESS
    damping: float = HOLD_DAMPING
    env_cfg: Any = None
    env_overrides: dict[str, Any] = field(default_factory=dict)
    mirror_average: bool = False  # a policy acting with the mean of itself and its mirror image
    mirrored: bool = False  # a policy acting as its mirror image (a route's mirror: target)
    checkpoint: str | None = None  # where a trained policy was loaded from (recorded for route targets)
    routes: dict[str, "Controller"] = field(default_factory=dict)  # controller.route: fall axis -> its controller
    route_halfwidth_deg: float = ROUTE_HALFWIDTH_DEG  # controller.route_halfwidth_deg

    def record(self) -> dict[str, Any]:
        """What results.json and sweep files say about the controller."""
        locked = {"lock_directions": self.lock_directions,
                  "lock_halfwidth_deg": float(self._env_key("lock_halfwidth_deg", LOCK_HALFWIDTH_DEG))} if self.lock_directions else {}
        routed = {"route": {axis: {**sub.record(), **({"checkpoint": sub.checkpoint} if sub.checkpoint else {})}
                            for axis, sub in self.routes.items()},
                  "route_halfwidth_deg": self.route_halfwidth_deg} if self.routes else {}
        return {"controller": self.name, **({"mirror_average": True} if self.mirror_average else {}),
                **({"mirrored": True} if self.mirrored else {}),
                **({"rest_hold": True} if self.rest_hold else {}), **locked, **routed}

    @property
    def label(self) -> str:
        """The name files and printouts give it: ``<name>_routed`` with a route, which is no longer plain locked or freed."""
        return f"{self.name}_routed" if self.routes else self.name

    def split(self, directions_deg: Sequence[float]) -> list[tuple["Controller", list[int]]]:
        """The fall state machine of ``controller.route``: which controller drives each fall, given the
        direction its pelvis IMU sensed at the fall's start. A fall within ``route_halfwidth_deg`` of a
        routed axis goes to that axis's controller (the nearest axis's, where sectors overlap), every
        other fall (and one standing upright, nan) to this controller without its routes. Returns
        (controller, fall indices) pairs, this controller's first."""
        own = replace(self, routes={})
        groups: dict[str | None, list[int]] = {None: []}
        for i, d in enumerate(directions_deg):
            groups.setdefault(nearest_axis(d, self.routes, self.route_halfwidth_deg), []).append(i)
        return [(own if axis is None else self.routes[axis], idx) for axis, idx in groups.items() if idx]

    @property
    def rest_hold(self) -> bool:
        """Whether the motors hold still once the fall is over (env.rest_hold, in the env it runs in)."""
        return bool(self._env_key("rest_hold", False))

    @property
    def lock_directions(self) -> list[str]:
        """The axes near which falls are held locked from their start (env.lock_directions, in the env it runs in)."""
        return [str(d) for d in self._env_key("lock_directions", [])]

    def _env_key(self, key: str, default: Any) -> Any:
        env = self.runs_in(self.env_cfg) if self.env_cfg is not None else self.env_overrides
        return env.get(key, default) if env is not None else default

    def runs_in(self, env_cfg: Any) -> Any:
        """The env configuration this controller runs in, given the caller's: ``env_overrides`` applied."""
        return OmegaConf.merge(env_cfg, self.env_overrides) if self.env_overrides else env_cfg


def policy_controller(actor, device: str | torch.device = "cpu", env_cfg: Any = None,
                      mirror_average: bool = False, mirrored: bool = False) -> Controller:
    """A SAC actor's mean action (tanh of the Gaussian's mean), as the thesis tests it (4.2).

    ``mirror_average``: act with the mean of the actor and its mirror image
    (:class:`~safefall.simulation.symmetry.MirrorAveraged`, not in the thesis), so a mirrored
    fall gets exactly the mirrored commands; results and sweeps record ``"mirror_average": true``.
    ``mirrored``: act as the actor's mirror image (:class:`~safefall.simulation.symmetry.Mirrored`),
    a left-trained actor driving right falls; recorded as ``"mirrored": true``."""
    device = torch.device(device)
    if mirror_average:
        actor = mirror_averaged_actor(actor, env_cfg)
    if mirrored:
        actor = mirror_actor(actor, env_cfg)

    @torch.no_grad()
    def act(td: TensorDictBase) -> TensorDictBase:
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            out = actor(td.select("observation").to(device))
        return td.set("action", out.get("action").to(td.device))

    return Controller("policy", "motors", act, env_cfg=env_cfg, mirror_average=mirror_average, mirrored=mirrored)


def mirror_averaged_actor(actor, env_cfg: Any = None):
    """``actor`` as :class:`~safefall.simulation.symmetry.MirrorAveraged`, with the mirror maps of the
    inputs it was trained on (``env_cfg.observe_arms``; the defaults' without an env config)."""
    from safefall.simulation.symmetry import mirror_averaged

    return mirror_averaged(actor, default_humanoid(), _observation_keys(env_cfg))


def mirror_actor(actor, env_cfg: Any = None):
    """``actor``'s mirror image (:class:`~safefall.simulation.symmetry.Mirrored`), with the mirror maps
    of the inputs it was trained on."""
    from safefall.simulation.symmetry import mirrored

    return mirrored(actor, default_humanoid(), _observation_keys(env_cfg))


def _observation_keys(env_cfg: Any) -> list[str]:
    """The policy's input keys in the env it was trained in (``env_cfg.observe_arms``; the defaults' without one)."""
    observe_arms = bool(env_cfg.get("observe_arms", False)) if env_cfg is not None else False
    return list(policy_observation_keys(observe_arms))


def load_actor(path: str | Path, device: str | torch.device = "cpu"):
    """The trained actor saved in ``policy.pt`` (or a folder holding it), loaded with
    ``weights_only``, and the env configuration beside it (``config.yaml``; None if absent)."""
    from torchrl.data import Bounded

    from safefall import checkpoint as ckpt
    from safefall.learning.agent import make_sac_agent

    path = Path(path)
    file = ckpt.policy_file(path)
    if not file.is_file():
        raise ckpt.CheckpointError(f"no policy at {path}: expected a policy.pt file or a folder holding one "
                                   "(a training run directory or a controllers/<name>/ folder)")
    saved = ckpt.load(file)
    try:
        arch = OmegaConf.create({"hidden_units": saved["hidden_units"], "hidden_layers": saved["hidden_layers"],
                                 "input_scaled_init": False, "normalise_inputs": bool(saved.get("normalise_inputs", False))})
        actor, _, _ = make_sac_agent(Bounded(-1.0, 1.0, shape=(len(ACTUATED_JOINTS),)), saved["input_scale"], arch, device)
        actor.load_state_dict(saved["actor"])
    except (KeyError, RuntimeError, TypeError) as err:
        raise ckpt.CheckpointError(f"{file} is not a safefall policy ({err})") from None
    run = folder_run_config(file)
    return actor, run.env if run is not None else None


def folder_run_config(path: str | Path) -> Any:
    """The run configuration beside a policy: ``config.yaml`` in the folder ``path`` is or holds; None if absent."""
    config = policy_folder(path) / "config.yaml"
    return load_run_config(config) if config.is_file() else None


def policy_folder(path: str | Path) -> Path:
    """The folder of a policy: ``path`` itself, or the folder holding a ``policy.pt`` file."""
    path = Path(path)
    return path if path.is_dir() else path.parent


def load_policy(path: str | Path, device: str | torch.device = "cpu", mirror_average: bool | None = None,
                rest_hold: bool | None = None, lock_directions: list[str] | None = None,
                lock_halfwidth_deg: float | None = None, route: dict[str, str] | None = None,
                route_halfwidth_deg: float | None = None, mirrored: bool = False) -> Controller:
    """Rebuild a trained policy from ``policy.pt`` (or a folder holding it, with its ``config.yaml``).

    ``mirror_average`` (see ``policy_controller``): None takes the folder's own choice
    (``controller.mirror_average`` in its config.yaml; off if absent), so a shipped controller acts
    as it was measured. Refused for a policy trained on left or right falls: its mirror image
    would act on falls it never saw. ``rest_hold`` (``controller.rest_hold``): the motors hold
    still once the fall is over; None takes the folder's ``controller.rest_hold``, else the env it
    trained in. ``lock_directions`` / ``lock_halfwidth_deg`` (``controller.lock_*``): falls near those
    axes are held locked from their start and the policy drives the others; None, likewise.
    ``route`` / ``route_halfwidth_deg`` (``controller.route*``, see ``with_route``): falls near those
    axes go to other controllers; None takes the folder's ``controller.route`` (its controller folders
    relative to the folder, e.g. ``../backward``), else none. ``mirrored``: the policy acts as its
    mirror image (``policy_controller``), as a route's ``mirror:`` target does."""
    actor, env_cfg = load_actor(path, device)
    controller = policy_controller(actor, device, env_cfg, resolve_mirror_average(path, mirror_average), mirrored)
    controller.checkpoint = str(path)
    layers = resolve_layers(path, {"rest_hold": rest_hold, "lock_directions": lock_directions,
                                   "lock_halfwidth_deg": lock_halfwidth_deg})
    controller.env_overrides = {**controller.env_overrides, **layers}
    if mirrored and controller.lock_directions:
        raise ValueError(f"{path} locks falls near {controller.lock_directions} (controller.lock_directions); "
                         "its mirror image would lock the wrong side. Mirror a controller without lock_directions")
    run = folder_run_config(path)
    if route is None and run is not None:  # a folder's own route: its controller folders relative to it
        route = {axis: _relative_target(path, str(target)) for axis, target in (run.controller.get("route") or {}).items()}
    if route_halfwidth_deg is None and run is not None:
        route_halfwidth_deg = run.controller.get("route_halfwidth_deg")
    return with_route(controller, route, route_halfwidth_deg, device)


def with_route(controller: Controller, route: dict[str, str] | None, halfwidth_deg: float | None = None,
               device: str | torch.device = "cpu", stiffness: float = HOLD_STIFFNESS,
               damping: float = HOLD_DAMPING) -> Controller:
    """``controller`` as a fall state machine (``controller.route``, not in the thesis): the falls its
    pelvis IMU senses, at their start, within ``halfwidth_deg`` (default 45) of an axis of ``route``
    go to that axis's controller (``locked``, ``freed``, or a controller folder, loaded with its own
    choices and env, and without a route of its own; ``mirror:<folder>``, that folder's controller
    as its mirror image, so a left-trained one drives right falls), the others to ``controller``. Each
    controller runs its falls in the env it was trained in, as an exoskeleton that switches
    between controllers at the fall's start would; ``run_falls`` does the split. Empty or None
    ``route``: ``controller`` unchanged."""
    if not route:
        return controller
    from safefall.config import check_route, split_mirror

    route = {str(axis): str(target) for axis, target in dict(route).items()}
    check_route(route, halfwidth_deg)  # a ConfigError (a ValueError) naming the axis or folder
    def load(target: str) -> Controller:
        mirror, folder = split_mirror(target)
        return load_policy(folder, device, route={}, mirrored=mirror)

    routes = {axis: baseline_controller(target, stiffness, damping) if target in BASELINES else load(target)
              for axis, target in route.items()}
    halfwidth = ROUTE_HALFWIDTH_DEG if halfwidth_deg is None else float(halfwidth_deg)
    return replace(controller, routes=routes, route_halfwidth_deg=halfwidth)


def _relative_target(folder: str | Path, target: str) -> str:
    """A route target of the folder's own config.yaml, its controller folder taken relative to the folder (``mirror:`` kept)."""
    from safefall.config import MIRROR_PREFIX, split_mirror

    if target in BASELINES:
        return target
    mirror, path = split_mirror(target)
    return (MIRROR_PREFIX if mirror else "") + str(policy_folder(folder) / path)


#: ``controller`` keys that layer an ``env`` key of the same name on a trained policy at test time,
#: whatever its training env said: the fall state machine around the policy (not in the thesis).
TEST_TIME_LAYERS: tuple[str, ...] = ("rest_hold", "lock_directions", "lock_halfwidth_deg")


def resolve_layers(path: str | Path, requested: dict[str, Any]) -> dict[str, Any]:
    """The env overrides of ``TEST_TIME_LAYERS`` for the policy at ``path``: each ``requested`` value,
    else the folder's ``controller.<key>`` (its config.yaml); a key that is None in both is left
    out, so the training env's own value stays in force."""
    run = folder_run_config(path)
    layers = {}
    for key in TEST_TIME_LAYERS:
        value = requested.get(key)
        if value is None and run is not None:
            value = run.controller.get(key)
        if OmegaConf.is_config(value) or isinstance(value, tuple):
            value = list(value)
        if value is not None:
            layers[key] = value
    return layers


def resolve_mirror_average(path: str | Path, requested: bool | None) -> bool:
    """Whether the policy at ``path`` acts mirror-averaged: ``requested``, or the folder's config.yaml
    when None (``controller.mirror_average``, else ``train.mirror_average``: a run that selected its
    checkpoint averaged acts averaged); True is refused for a policy whose training falls are not mirror-invariant."""
    from safefall.simulation.symmetry import MIRROR_INVARIANT

    run = folder_run_config(path)
    if requested is None and run is not None:  # a shipped folder's controller.mirror_average, else train.mirror_average
        chosen = run.controller.get("mirror_average")
        requested = chosen if chosen is not None else run.train.get("mirror_average", False)
    if requested and run is not None and run.direction.name not in MIRROR_INVARIANT:
        raise ValueError(f"controller.mirror_average: {path} was trained on {run.direction.name} falls, whose mirror "
                         f"images it never saw; valid for policies trained on {list(MIRROR_INVARIANT)}")
    return bool(requested)


def make_controller(cfg: Any) -> Controller:
    """``cfg.controller``: a baseline (``baseline_controller``) or ``policy``, a trained SAC policy from
    ``checkpoint``; with ``controller.route``, a fall state machine over several (``with_route``)."""
    c = cfg.controller
    name = c.name
    if name not in CONTROLLERS:
        raise ValueError(f"unknown controller {name!r}; valid choices: {sorted(CONTROLLERS)}")
    route, halfwidth = c.get("route"), c.get("route_halfwidth_deg")
    if name == "policy":
        return load_policy(cfg.checkpoint, cfg.device, c.get("mirror_average"), c.get("rest_hold"),
                           c.get("lock_directions"), c.get("lock_halfwidth_deg"), route, halfwidth)
    gains = _hold_gains(cfg)
    return with_route(baseline_controller(name, *gains), route, halfwidth, cfg.get("device", "cpu"), *gains)


def _hold_gains(cfg: Any) -> tuple[float, float]:
    """The locked baseline's hold (``controller.stiffness`` / ``damping``; section 4.2's where unset)."""
    return float(cfg.controller.get("stiffness", HOLD_STIFFNESS)), float(cfg.controller.get("damping", HOLD_DAMPING))



def baseline_controller(name: str, stiffness: float = HOLD_STIFFNESS, damping: float = HOLD_DAMPING) -> Controller:
    """``locked``: the state of the art (PD hold of the initial pose, actuation removed); ``freed``:
    the joints left free (zero motor torque, no hold residual and no set-point servo whatever the env says)."""
    if name == "locked":
        return Controller("locked", "locked", zero_policy, float(stiffness), float(damping))
    return Controller("freed", "motors", zero_policy, env_overrides={"hold_residual": 0.0, "setpoint": {"enabled": False}})


def evaluation_falls(cfg: Any) -> list[FallSpec]:
    """The nine test cases of ``cfg.direction`` or, with ``cases=FILE``, the falls in that file."""
    if cfg.get("cases"):
        return load_falls(cfg.cases)
    return test_cases(cfg.direction.name, as_dataclass(FallsConfig, cfg.env.falls))


@torch.no_grad()
def run_falls(env_cfg: Any, controller: Controller, falls: list[FallSpec], *, control_hz: float,
              substeps: int, seed: int, device: str = "cpu", record: bool = False, sums: bool = False,
              input_scale: torch.Tensor | None = None) -> tuple[dict[str, dict[str, Any]], list[dict] | None]:
    """Run every fall to the end of its episode in one batched env, one batched policy call per
    control step. Returns each fall's impacts (by name) and, with ``record``, each fall's full-rate
    time series (``t``, actuator torques, angles and speeds, part heights, torso velocity).

    With ``sums``, each fall's entry also holds ``episode_sums``: every reward term (section
    4.1.3) summed over the episode, and ``torso_tilt``, the sum of (1 - cos tilt) of the torso,
    whatever its reward weight: what the reward saw of the fall, for diagnosis.

    A routed controller (``controller.route``) runs each of its controllers' falls in that
    controller's own env, split by the direction each fall's pelvis IMU senses at its start."""
    if controller.routes:
        return _run_routed(env_cfg, controller, falls, control_hz=control_hz, substeps=substeps, seed=seed,
                           device=device, record=record, sums=sums, input_scale=input_scale)
    env = make_environment(controller.runs_in(env_cfg), FixedFalls(falls), num_envs=len(falls), control_hz=control_hz,
                           substeps=substeps, actuation=controller.actuation,
                           locked_stiffness=controller.stiffness, locked_damping=controller.damping,
                           seed=seed, device=device, input_scale=input_scale)
    base = env.base_env
    td = env.reset()
    frames: list[dict[str, np.ndarray]] = []
    totals = {t: np.zeros(len(falls)) for t in (*TERMS, "torso_tilt")}
    for _ in range(base.max_steps):
        td = env.step(controller.policy(td))
        if sums:
            nxt = td["next"]
            for t in TERMS:
                totals[t] += nxt["reward_terms", t].numpy()[:, 0]
            totals["torso_tilt"] += 1.0 - nxt["torso_cos_tilt"].numpy()[:, 0]
        if record:
            snap = base.snapshot()
            snap["actuator_torque"] = td["next", "actuator_torque"].numpy().astype(np.float64)
            snap["t"] = td["next", "time"].numpy()[:, 0].astype(np.float64)
            frames.append(snap)
        td = step_mdp(td)
    rec = base.impacts
    cases = {}
    for i, fall in enumerate(falls):
        case = summarise(rec.max_force[i], rec.impact_velocity[i], rec.hit[i], rec.first_contact_s[i],
                         head=rec.head_injury(i))
        case["fall"] = fall.to_dict()
        if sums:
            case["episode_sums"] = {t: float(v[i]) for t, v in totals.items()}
        cases[fall.name] = case
    series = None
    if record:
        stacked = {k: np.stack([f[k] for f in frames], 1) for k in frames[0]}  # [N, T, ...]
        series = [{k: v[i] for k, v in stacked.items()} | {"first_contact_s": rec.first_contact_s[i].copy()}
                  for i in range(len(falls))]
    env.close()
    return cases, series


def sensed_directions(env_cfg: Any, falls: list[FallSpec], seed: int = 0) -> list[float]:
    """Each fall's direction as its pelvis IMU senses it at the fall's start (deg; nan upright):
    what a fall state machine reads to choose a controller (``FallEnv.sensed_direction_deg``)."""
    env = make_environment(env_cfg, FixedFalls(falls), num_envs=len(falls), control_hz=float(env_cfg.control_hz),
                           substeps=int(env_cfg.substeps), seed=seed)
    env.reset()
    directions = [env.base_env.sensed_direction_deg(i) for i in range(len(falls))]
    env.close()
    return directions


def _run_routed(env_cfg: Any, controller: Controller, falls: list[FallSpec], **kw: Any
                ) -> tuple[dict[str, dict[str, Any]], list[dict] | None]:
    """``run_falls`` of a routed controller: each controller's falls in its env, merged in ``falls``' order."""
    cases: dict[str, dict[str, Any]] = {}
    series: list[dict] | None = [{}] * len(falls) if kw["record"] else None
    for sub, idx in controller.split(sensed_directions(controller.runs_in(env_cfg), falls, kw["seed"])):
        part, part_series = run_falls(sub.env_cfg or env_cfg, sub, [falls[i] for i in idx], **kw)
        cases.update(part)
        for i, s in zip(idx, part_series or ()):
            series[i] = s
    return {f.name: cases[f.name] for f in falls}, series


def summary(cases: dict[str, dict[str, Any]]) -> dict[str, Any]:
    head_v = [c["bodies"]["head"]["impact_velocity_mps"] for c in cases.values() if c["head_hit"]]
    hic = [c["bodies"]["head"]["hic15"] for c in cases.values() if "hic15" in c["bodies"]["head"]]
    return {"cases": len(cases), "head_hits": sum(c["head_hit"] for c in cases.values()),
            "max_head_impact_velocity_mps": max(head_v) if head_v else None,
            "max_head_hic15": max(hic) if hic else None}


def decimate(series: dict[str, np.ndarray], every: int) -> dict[str, Any]:
    """The plotted part of a case's time series, every ``every``-th sample, as JSON lists."""
    return {"t": series["t"][::every].round(4).tolist(),
            "actuator_torque": series["actuator_torque"][::every].round(2).tolist(),
            "part_heights": {p: series["part_heights"][::every, i].round(4).tolist() for i, p in enumerate(PART_NAMES)}}


def evaluate_controller(cfg: Any, controller: Controller, falls: list[FallSpec]) -> dict[str, Any]:
    """Impacts, rubric (E1-E6) and plot time series of one controller on ``falls``.

    The falls run together with their arms-at-the-sides variants (for E6) in one batched env."""
    side = [replace(f, name=f"{f.name}#arms_side", arms=arm_pose("side")) for f in falls]
    env_cfg = controller.env_cfg or cfg.env
    every = max(1, int(round(cfg.task.control_hz / cfg.task.series_hz)))
    cases, series = run_falls(env_cfg, controller, falls + side, control_hz=cfg.task.control_hz,
                              substeps=cfg.task.substeps, seed=cfg.seed, device=cfg.device, record=True)
    rubric_cfg = RubricConfig(**cfg.rubric) if cfg.get("rubric") else RubricConfig()
    humanoid = default_humanoid()
    ranges = humanoid.actuated_ranges
    out = {}
    for i, fall in enumerate(falls):
        case = cases[fall.name]
        case["rubric"] = score_case(series[i], case, series[i]["first_contact_s"], ranges,
                                    cases[side[i].name]["head_hit"], rubric_cfg)
        case["timeseries"] = decimate(series[i], every)
        out[fall.name] = case
    return {**controller.record(), "direction": cfg.direction.name, "control_hz": float(cfg.task.control_hz),
            "seed": int(cfg.seed), "cases": out, "summary": summary(out)}


def evaluate(cfg: Any, controller: Controller | None = None, falls: list[FallSpec] | None = None) -> dict[str, Any]:
    """The nine-case (or file, or ``falls``) evaluation of ``cfg.controller`` as the results.json
    dict; with ``baseline`` (locked by default) the baseline's evaluation of the same falls sits
    under ``"baseline"`` for the comparison figures."""
    controller = controller or make_controller(cfg)
    falls = evaluation_falls(cfg) if falls is None else falls
    results = evaluate_controller(cfg, controller, falls)
    baseline = cfg.get("baseline")
    if baseline and (baseline != controller.name or controller.routes):
        results["baseline"] = evaluate_controller(cfg, run_baseline(cfg, baseline), falls)
    return results


def run_baseline(cfg: Any, name: str | None = None) -> Controller:
    """The run's baseline (``name``, else ``cfg.baseline``: locked or freed) with its hold gains
    (``controller.stiffness`` / ``damping``) and nothing else of ``cfg.controller``: a routed
    controller is compared with the plain baseline, not with a routed one."""
    return baseline_controller(name or cfg.baseline, *_hold_gains(cfg))


def format_table(results: dict[str, Any]) -> str:
    """A terminal table: per case, head hit and impact velocity, and the max force per category."""
    def v(x):
        return "   -" if x is None else f"{x:4.2f}"
    w = max([6, *map(len, results["cases"])])  # any's cases are "backward_T_AB" long
    head = (f"{'case':{w}s} {'head':>5s} {'head v':>7s} {'head F':>8s} {'HIC15':>6s} {'peak g':>6s} {'torso/waist F':>14s} "
            f"{'pelvis/thigh/u.arm F':>21s} {'shin/knee/l.arm F':>18s}")
    lines = [f"controller={results['controller']} direction={results['direction']} "
             f"control={results['control_hz']:g} Hz", head, "-" * len(head)]
    for name, c in results["cases"].items():
        cat = c["categories"]
        hd = c["bodies"]["head"]
        lines.append(f"{name:{w}s} {'HIT' if c['head_hit'] else 'no':>5s} {v(hd['impact_velocity_mps']):>7s} "
                     f"{cat['head']['max_force_N']:8.0f} {hd.get('hic15', float('nan')):6.0f} "
                     f"{hd.get('peak_acceleration_g', float('nan')):6.1f} {cat['torso_waist']['max_force_N']:14.0f} "
                     f"{cat['pelvis_thighs_upper_arms']['max_force_N']:21.0f} "
                     f"{cat['shins_knees_lower_arms']['max_force_N']:18.0f}")
    s = results["summary"]
    lines.append(f"head hits: {s['head_hits']} of {s['cases']}; max head impact velocity: "
                 f"{v(s['max_head_impact_velocity_mps']).strip()} m/s (velocity toward the floor, forces in N; "
                 "HIC15 and peak head acceleration in g, soft contacts: for comparing controllers)")
    if all("rubric" in c for c in results["cases"].values()):
        from safefall.reporting.rubric import rubric_table
        lines += ["rubric (Table 4.2, computed):", rubric_table(results)]
    return "\n".join(lines)
