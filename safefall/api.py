"""safefall's Python entry points, without Hydra: the fall task, its test cases, a shipped
controller and the thesis's evaluation (section 4.2).

    import safefall
    env = safefall.make_env("forward", num_envs=4)            # training's TorchRL env
    policy = safefall.load_controller("controllers/forward")  # a TorchRL policy, mean action
    results = safefall.evaluate(policy, "forward")            # the results.json dict
    print(results["summary"]["head_hits"])

A Gymnasium version of the task is registered on import as ``safefall/ExoFall-v0``
(:mod:`safefall.gym_env`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Sequence

from omegaconf import OmegaConf
from tensordict import TensorDictBase
from tensordict.nn import InteractionType, ProbabilisticTensorDictModule, TensorDictModuleBase
from torchrl.envs import TransformedEnv

from safefall.config import ControllerConfig, EnvConfig, TaskConfig, as_dataclass, fall_sampler
from safefall.learning.factory import make_environment
from safefall.simulation.falls import FallsConfig, FallSpec, check_direction
from safefall.simulation.falls import test_cases as _test_cases

#: what ``evaluate`` accepts as a policy: a TorchRL module (or any callable TensorDict ->
#: TensorDict that writes ``"action"`` from ``"observation"``), a controller folder or policy.pt
#: path, or the name of a baseline
PolicyLike = Callable[[TensorDictBase], TensorDictBase] | str | Path


def env_config(base: Any = None, **overrides: Any):
    """The fall env's configuration (``EnvConfig``, the defaults of ``conf/env/fall.yaml``, or
    ``base``: e.g. a loaded controller's ``.env_config``) with overrides by dotted key or nested
    mapping, e.g. ``env_config(**{"falls.mass_kg": [60, 100]})`` or
    ``env_config(reward={"upright": 0.1})``; an unknown key is a clear error."""
    cfg = OmegaConf.structured(EnvConfig)
    if base is not None:
        cfg = OmegaConf.merge(cfg, base)
    for key, value in overrides.items():
        if "." in key:
            OmegaConf.update(cfg, key, value, merge=True)
        else:
            cfg = OmegaConf.merge(cfg, {key: value})
    return cfg


def make_env(direction: str = "forward", num_envs: int = 1, control_hz: float = 100.0, seed: int | None = None,
             env: Any = None, **overrides: Any) -> TransformedEnv:
    """The transformed env training uses: ``num_envs`` falls of ``direction`` drawn from the training
    distribution (section 4.1.2, mass included), the action filter (30 Hz by default) and the
    policy's 97 inputs under ``"observation"``; each fall's total mass (kg) is also under ``"mass"`` [N, 1].

    ``control_hz`` keeps the training physics step (5 ms) or a finer one (1 ms at 1 kHz, the test
    rate). ``env`` is the configuration to start from instead of the defaults: pass a loaded
    controller's ``.env_config`` to roll it out in the env it was trained in (the shipped backward
    controller filters at the thesis's code's 4.8 Hz). ``overrides`` are ``env.*`` keys (``env_config``)."""
    check_direction(direction)
    cfg = env_config(env, **overrides)
    return fall_env(cfg, fall_sampler(direction, cfg), num_envs=num_envs, control_hz=control_hz, seed=seed)


def fall_env(cfg, falls, *, num_envs: int, control_hz: float, seed: int | None = None,
             record_head_acceleration: bool = True) -> TransformedEnv:
    """The transformed fall env of ``cfg`` at ``control_hz``, keeping the configured physics step
    (or a finer one: 1 ms at 1 kHz); what ``make_env`` and the Gymnasium env build."""
    substeps = max(1, round(cfg.control_hz * cfg.substeps / control_hz))
    return make_environment(cfg, falls, num_envs=num_envs, control_hz=control_hz, substeps=substeps, seed=seed,
                            record_head_acceleration=record_head_acceleration)


def test_cases(direction: str = "forward", **overrides: Any) -> list[FallSpec]:
    """The nine test cases of section 4.2 (T0, T_M-, T_M+, T_F-, T_F+, T_L, T_R, T_AS, T_AB) as
    ``FallSpec``s, for the training ranges of ``env.falls`` (``overrides``, as in ``make_env``)."""
    check_direction(direction)
    return _test_cases(direction, as_dataclass(FallsConfig, env_config(**overrides).falls))


test_cases.__test__ = False  # a library function, not a pytest test


def load_controller(path: str | Path, device: str = "cpu", mirror_average: bool | None = None,
                    rest_hold: bool | None = None, lock_directions: Sequence[str] | None = None,
                    lock_halfwidth_deg: float | None = None, route: dict[str, str] | None = None) -> TensorDictModuleBase:
    """A trained controller (``controllers/<name>/``, a run directory or a ``policy.pt``) as a TorchRL
    policy module: TensorDict with ``"observation"`` in, ``"action"`` out, the Gaussian's mean action
    (tanh of its mean, as the thesis tests it, 4.2) unless an exploration type is set around it.

    Loaded with ``torch.load(..., weights_only=True)``; a missing or foreign file raises
    ``CheckpointError``. The env configuration it was trained in rides along as ``.env_config``
    (None without a ``config.yaml``), and ``evaluate`` uses it.

    ``mirror_average=True`` wraps it as ``MirrorAveraged`` (not in the thesis): the mean of the
    policy and its mirror image, exactly mirror-symmetric; for policies trained forward, backward
    or any (refused for left and right). None (the default) takes the folder's own choice
    (``controller.mirror_average`` in its config.yaml), False the policy alone.

    ``rest_hold`` (``controller.rest_hold``, not in the thesis): the motors hold still once the fall
    is over; it rides along in ``.env_config`` (``env.rest_hold``), which ``evaluate`` runs in. None
    takes the folder's choice. So do ``lock_directions`` and ``lock_halfwidth_deg``
    (``controller.lock_*``, not in the thesis): falls sensed near those axes at their start are
    held locked and the policy drives the rest.

    A folder that routes falls to other controllers (``controller.route``, e.g. ``controllers/any``)
    is refused: its controllers act in different envs (the backward one filters at 4.8 Hz), which
    one policy module cannot; so is a non-empty ``route``. ``evaluate`` runs it whole; ``route={}``
    loads its own policy alone."""
    from safefall.reporting.evaluate import (folder_run_config, load_actor, mirror_averaged_actor, resolve_layers,
                                             resolve_mirror_average)

    run = folder_run_config(path)
    routed = route if route is not None else (run.controller.get("route") if run is not None else None)
    if routed:
        raise ValueError(f"{path} with controller.route {dict(routed)} is a fall state machine whose controllers "
                         "run in their own envs, which one policy module cannot; use safefall.evaluate(path, ..., "
                         "route=...) to run it whole, or load_controller(path, route={}) for its own policy alone")

    actor, env_cfg = load_actor(path, device)
    for module in actor.modules():
        if isinstance(module, ProbabilisticTensorDictModule):
            module.default_interaction_type = InteractionType.DETERMINISTIC
    if resolve_mirror_average(path, mirror_average):
        actor = mirror_averaged_actor(actor, env_cfg)
    layers = resolve_layers(path, {"rest_hold": rest_hold, "lock_directions": lock_directions,
                                   "lock_halfwidth_deg": lock_halfwidth_deg})
    if layers:
        env_cfg = env_config(env_cfg, **layers)
    actor.env_config = env_cfg
    return actor.eval()


def evaluate(policy: PolicyLike, direction: str = "forward", cases: Sequence[FallSpec] | str | Path | None = None, *,
             control_hz: float = 1000.0, baseline: str | None = None, seed: int = 0, device: str = "cpu",
             mirror_average: bool | None = None, rest_hold: bool | None = None,
             lock_directions: Sequence[str] | None = None, lock_halfwidth_deg: float | None = None,
             route: dict[str, str] | None = None, route_halfwidth_deg: float | None = None,
             **overrides: Any) -> dict[str, Any]:
    """Run ``policy`` on ``cases`` (the nine test cases of ``direction`` by default, or a list of
    ``FallSpec``s, or a falls file) at the test rate (1 kHz) and score them as ``python run.py
    task=evaluate`` does: impacts per Table 2 part, head HIC15, the computed rubric E1-E6.

    Returns the results.json dictionary (``results["cases"]["T0"]["head_hit"]``,
    ``results["summary"]``...). ``policy`` is a TorchRL module or callable (``load_controller``'s,
    your own), a controller path, or ``"locked"`` / ``"freed"``; ``baseline="locked"`` adds the
    locked joints on the same falls under ``"baseline"``. ``mirror_average`` applies to a controller
    path (``load_controller``'s option; None: the folder's choice), and so do ``rest_hold`` and ``lock_*``,
    which for any other policy are keys of the env it runs in. ``route`` (``controller.route``, not in
    the thesis) makes any of them a fall state machine: ``{"backward": "controllers/backward",
    "left": "locked"}`` hands the falls sensed at their start within ``route_halfwidth_deg`` (45) of
    those axes to those controllers, each in its own env; None takes a folder's choice. ``overrides``
    are ``env.*`` keys for a policy that brings no env configuration of its own."""
    from safefall.reporting import evaluate as ev

    check_direction(direction)
    layers = {"rest_hold": rest_hold, "lock_directions": None if lock_directions is None else list(lock_directions),
              "lock_halfwidth_deg": lock_halfwidth_deg}
    from_folder = isinstance(policy, (str, Path)) and str(policy) not in ("locked", "freed")
    if not from_folder:  # no folder to layer them on: keys of the env the policy runs in
        overrides = {**overrides, **{k: v for k, v in layers.items() if v is not None}}
    cfg = OmegaConf.create({"env": env_config(**overrides), "task": OmegaConf.structured(TaskConfig(name="evaluate")),
                            "direction": {"name": direction}, "seed": int(seed), "device": device,
                            "controller": OmegaConf.structured(ControllerConfig(name="policy")),
                            "baseline": baseline, "cases": str(cases) if isinstance(cases, (str, Path)) else None})
    cfg.task.control_hz = float(control_hz)
    cfg.task.substeps = 1
    if isinstance(policy, (str, Path)) and str(policy) in ("locked", "freed"):
        cfg.controller.name, cfg.controller.route, cfg.controller.route_halfwidth_deg = str(policy), route, route_halfwidth_deg
        controller = ev.make_controller(cfg)
    elif from_folder:
        controller = ev.load_policy(policy, device, mirror_average, **layers, route=route,
                                    route_halfwidth_deg=route_halfwidth_deg)
    elif isinstance(policy, TensorDictModuleBase) or callable(policy):
        env_cfg = getattr(policy, "env_config", None)
        from safefall.simulation.symmetry import MirrorAveraged

        controller = ev.with_route(ev.Controller("policy", "motors", _mean_action(policy), env_cfg=env_cfg,
                                                 mirror_average=isinstance(policy, MirrorAveraged)),
                                   route, route_halfwidth_deg, device)
    else:
        raise TypeError(f"policy must be a TorchRL module or callable, a controller path, or 'locked' / 'freed'; "
                        f"got {type(policy).__name__}")
    falls = None  # the nine test cases or cfg.cases' file (ev.evaluation_falls)
    if cases is not None and not isinstance(cases, (str, Path)):
        falls = list(cases)
        if not falls or not all(isinstance(f, FallSpec) for f in falls):
            raise TypeError("cases must be a non-empty list of FallSpec, a falls file, or None (the nine test cases)")
    return ev.evaluate(cfg, controller, falls)


def _mean_action(policy: Callable[[TensorDictBase], TensorDictBase]) -> Callable[[TensorDictBase], TensorDictBase]:
    """The policy without gradients, its action written back into the env's TensorDict."""
    import torch

    @torch.no_grad()
    def act(td: TensorDictBase) -> TensorDictBase:
        return td.set("action", policy(td.select("observation").clone()).get("action").to(td.device))

    return act
