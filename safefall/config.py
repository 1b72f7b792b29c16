"""Every setting of safefall, named once, with its default and meaning (CleanRL style).

These dataclasses are Hydra structured configs: ``conf/`` composes them and OmegaConf checks
types at start-up; :func:`validate` checks values and names the offending key. Defaults are the
thesis's (Appendix C, Tables 1-2; section 4.1) or, where it is silent, reference-facts.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Optional

import numpy as np

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, DictConfig, OmegaConf

from safefall.checkpoint import policy_file, training_checkpoint
from safefall.simulation.actuation import FirmwareLimits, MotorConfig, SetpointConfig
from safefall.learning.agent import ALPHA_SCALES, SAC_VERSIONS, UPDATE_ORDERS
from safefall.simulation.falls import DIRECTION_CHOICES, DIRECTIONS, MIX_FRACTIONS, FallSampler, FallsConfig
from safefall.simulation.env import LOCK_HALFWIDTH_DEG
from safefall.simulation.model import ACTUATED_JOINTS, HOLD_DAMPING, HOLD_STIFFNESS, PhysicsConfig, joint_ranges_deg
from safefall.simulation.symmetry import MIRROR_INVARIANT
from safefall.simulation.reward import RewardWeights
from safefall.reporting.rubric import RubricConfig

BASELINES = ("locked", "freed")  # the state of the art and the joints left free (section 4.2)
CONTROLLERS = (*BASELINES, "policy")
TASKS = ("train", "evaluate", "generalise", "noise", "summarise", "render")
WANDB_MODES = ("offline", "online", "disabled")
SAC_LOSSES = ("torchrl", "fused", "manual", "crossq")  # agent.loss


class ConfigError(ValueError):
    """A configuration value is invalid; the message names the key and the valid choices."""


@dataclass
class EnvConfig:
    kind: str = "fall"  # the safe-fall env (env=fall); env=gym selects GymEnvConfig
    num_envs: int = 1  # N falls stepped together
    control_hz: float = 100.0  # training control rate (4.1.2); tests run at task.control_hz
    substeps: int = 2  # physics steps per control step: timestep = 1 / (control_hz * substeps) = 5 ms
    episode_s: float = 2.0  # episode length (200 steps at 100 Hz)
    lowpass_cutoff_hz: float = 30.0  # action filter cut-off (4.1.2); the thesis's code used 4.8 Hz
    randomise_mass: bool = True  # training and validation falls draw their mass from env.falls.mass_kg (test cases fix theirs)
    input_noise: float = 0.0  # Appendix A noise, fraction of each input's max |value| (0.02 there); 0 = off
    probe_steps: int = 100000  # random-action steps measuring max |input| (Appendix A: 100,000), cached
    probe_envs: int = 64  # parallel falls of the probe
    contact_force_threshold_n: float = 1.0  # a floor contact counts as a hit from this normal force
    observe_arms: bool = False  # also give the policy the 9 upper-body joint angles (not in 4.1.4: the exo cannot sense them)
    actuation_delay_ms: float = 0.0  # command-to-motor delay, a whole number of physics steps (chapter 7's future work); 0 = off
    output_noise: float = 0.0  # Gaussian motor torque noise, fraction of peak torque (chapter 7's future work); 0 = off
    hold_residual: float = 0.0  # not in the thesis: the motors add this fraction of the locked baseline's hold (controller.stiffness / damping about the initial pose) to the command, so the policy acts as a residual on locked and a zero action is locked within the motor envelope; 0 = off
    rest_hold: bool = False  # not in the thesis: once the torso IMU's speed has passed rest_hold_fallen_mps and dropped below rest_hold_speed_mps, the motors hold that moment's joint angles (the locked spring-damper) and ignore the policy to the episode's end
    rest_hold_speed_mps: float = 0.1  # rest_hold: torso speed below which the fall is over (the rubric's rest speed)
    rest_hold_fallen_mps: float = 1.0  # rest_hold: torso speed that says the pilot is falling (rest is looked for only after it)
    rest_hold_dwell_s: float = 0.0  # rest_hold: how long the torso must stay below rest_hold_speed_mps before the hold (0 = at once)
    rest_hold_rate_radps: Optional[float] = None  # rest_hold: also the torso gyro's rate below this (rad/s) to count as rest; null = speed alone
    rest_hold_min_tilt_deg: Optional[float] = None  # rest_hold: also the torso tilted at least this far from upright (deg; the pilot lying) to count as rest; null = any tilt
    lock_directions: list[str] = field(default_factory=list)  # not in the thesis: falls whose direction, sensed at their start by the pelvis IMU, lies within lock_halfwidth_deg of one of these axes (forward | left | backward | right) are held by the locked baseline through the motors and the policy is ignored (a fall state machine); [] = off
    lock_halfwidth_deg: float = LOCK_HALFWIDTH_DEG  # lock_directions: how far off a locked axis a fall is still locked (deg); 37.5 = the sweep's bins 60-120 deg about left
    motor: MotorConfig = field(default_factory=MotorConfig)  # torque-speed envelope (safefall/simulation/actuation.py)
    setpoint: SetpointConfig = field(default_factory=SetpointConfig)  # not in the thesis, off by default: the action as joint target angles through a PD servo (safefall/simulation/actuation.py)
    physics: PhysicsConfig = field(default_factory=PhysicsConfig)  # safefall/simulation/model.py
    falls: FallsConfig = field(default_factory=FallsConfig)  # safefall/simulation/falls.py
    reward: RewardWeights = field(default_factory=RewardWeights)  # safefall/simulation/reward.py


@dataclass
class GymEnvConfig:
    kind: str = "gym"  # any Gymnasium continuous-control task, trained without reward rewriting
    id: str = "Pendulum-v1"  # Gymnasium id
    num_envs: int = 1  # parallel copies (SerialEnv)
    probe_steps: int = 5000  # random-action steps measuring max |input| (Eq. 4.2 scale), cached
    probe_envs: int = 1


@dataclass
class DirectionConfig:
    name: str = MISSING  # forward | left | backward | right (fall axis 0, 90, 180, 270 deg) | any (the full circle)
    min_entropy: float = MISSING  # minimum entropy per actuator, H_min (Table 1: 0.0 forward, -0.5 backward; conf/direction/ for the others)
    thesis_steps: int = MISSING  # environment steps preset=thesis trains (the thesis's 874,400 forward / 1,714,400 backward)


@dataclass
class ControllerConfig:
    name: str = MISSING  # locked | freed | policy
    stiffness: float = HOLD_STIFFNESS  # locked baseline: Nm/rad on the actuated joints (section 4.2)
    damping: float = HOLD_DAMPING  # locked baseline: Nms/rad
    mirror_average: Optional[bool] = None  # policy only, not in the thesis: act with the mean of the policy and its mirror image, (pi(o) + M_a pi(M_o o)) / 2, exactly mirror-symmetric (safefall/simulation/symmetry.py); for policies trained forward, backward or any; null = the checkpoint folder's own choice (its config.yaml), off if it names none
    rest_hold: Optional[bool] = None  # policy only, not in the thesis: once the fall is over (env.rest_hold's torso-speed test), the motors hold that pose and the policy is ignored, as a fall state machine would hand over; a test-time layer on a trained policy, whatever its training env said; null = the checkpoint folder's own choice (its config.yaml's controller.rest_hold, else its env.rest_hold)
    lock_directions: Optional[list[str]] = None  # policy only, not in the thesis: falls sensed within lock_halfwidth_deg of these axes at their start are held locked through the motors and the policy drives the rest (env.lock_directions), a test-time layer on a trained policy; null = the checkpoint folder's own choice, else its env's
    lock_halfwidth_deg: Optional[float] = None  # policy only: env.lock_halfwidth_deg for lock_directions; null = the folder's, else its env's
    route: Any = None  # not in the thesis: a fall state machine that hands each fall, by the direction its pelvis IMU senses at the fall's start, to another controller: a mapping fall axis (forward | left | backward | right) -> locked | freed | a controller folder (in a folder's config.yaml, relative to it) | mirror:<folder>, that folder's mirror image (a left-trained controller on right falls); falls within route_halfwidth_deg of an axis go to its controller (the nearest axis's), the others to this one; null = the checkpoint folder's own choice (off if it names none), {} = off (typed Any: Hydra would merge an override into a typed dict and refuse its new keys)
    route_halfwidth_deg: Optional[float] = None  # route: how far off an axis a fall still goes to its controller (deg); null = the folder's, else 45 (four 90-deg sectors)


@dataclass
class TaskConfig:
    name: str = MISSING  # train | evaluate
    control_hz: float = 1000.0  # evaluation rate: the exoskeleton's 1 kHz, used for the test cases (4.2)
    substeps: int = 1  # evaluation timestep 1 ms at 1 kHz
    series_hz: float = 100.0  # rate of the time series stored in results.json for plots


@dataclass
class AgentConfig:
    """SAC, Appendix C Table 1."""
    hidden_layers: int = 2  # hidden layers of every network
    hidden_units: int = 512  # units per hidden layer (ReLU)
    version: str = "v1"  # v1: the thesis's SAC with a state-value network; v2: target Q-nets, no V (Haarnoja 2018b); env=gym defaults to v2
    lr: float = 1e-4  # policy learning rate (and the critics', unless critic_lr)
    critic_lr: Optional[float] = None  # Q- and state-value learning rate; None = lr (Table 1: one rate for all)
    alpha_lr: float = 3e-4  # entropy weight learning rate
    alpha_init: float = 1.0  # initial entropy weight, on the scale agent.alpha_scale names
    alpha_scale: str = "per_actuator"  # per_actuator: alpha weighs the mean log-probability over the M actuators (Eq. 3.6-3.9; TorchRL's alpha = alpha_init / M); summed: the textbook's alpha on the summed log-probability (env=gym: alpha starts at 1 as in CleanRL / SB3)
    gamma: float = 0.99  # Bellman discount
    tau: float = 0.01  # Polyak rate of the state-value target
    buffer_size: int = 20000  # replay buffer (transitions); small on purpose (4.1.1)
    batch_size: int = 128  # minibatch per update
    rewrite: bool = True  # Eq. 4.1 reward rewriting (fall env only)
    rewrite_lambda: float = 0.98  # reward modification discount lambda
    rewrite_horizon: int = 20  # reward modification time horizon T
    n_step: int = 1  # not in the thesis: n-step TD targets, sum_{k<n} gamma^k r_{t+k} + gamma^n bootstrap, built per finished episode after Eq. 4.1 (1 = the thesis's one-step targets)
    input_scaled_init: bool = True  # Eq. 4.2 first-layer initialisation
    normalise_inputs: bool = False  # not in the thesis: every network divides its inputs by their max |value| (the probe's), so Adam steps all first-layer weights alike
    loss: str = "torchrl"  # torchrl (TorchRL's SACLoss v1) | fused (safefall/learning/fused_sac.py: same SAC v1, ~1.5x faster) | manual (safefall/learning/manual_sac.py: the fused loss's gradients written by hand, no autograd) | crossq (not in the thesis: CrossQ, Bhatt et al. 2024, on the fused loss: batch-renormalised critics that see (s, a) and (s', a') in one batch, no target networks; needs agent.version=v2)
    crossq_renorm_warmup: int = 100000  # agent.loss=crossq: critic updates over which BatchRenorm moves from batch statistics to its running ones (Bhatt et al.'s 100,000)
    adam_beta1: float = 0.9  # Adam's first-moment decay for every network (Kingma and Ba's 0.9; CrossQ uses 0.5)
    update_order: str = "joint"  # joint: every loss on the networks before the step, one Adam step (as TorchRL's sota SAC steps); sequential: the critics step first and the actor's loss reads them stepped (Haarnoja et al. 2018b, CleanRL)
    compile: bool = False  # torch.compile the loss and its backward (~1 min to compile; measured 1.06x on CPU)
    policy_average_tau: float = 0.0  # not in the thesis: validate and ship a Polyak average of the actor, this rate per update (0 = the actor itself)
    critic_layer_norm: bool = False  # not in the thesis: LayerNorm after every hidden layer of the Q- (and V-) nets, a critic that learns faster per sample (Ball et al. 2023)
    caps_temporal: float = 0.0  # not in the thesis: CAPS temporal smoothness weight, lambda_T ||mu(s) - mu(s')|| in the actor loss (Mysore et al. 2021; agent.loss=fused); 0 = off
    caps_spatial: float = 0.0  # not in the thesis: CAPS spatial smoothness weight, lambda_S ||mu(s) - mu(s + noise)|| (agent.loss=fused); 0 = off
    caps_sigma: float = 0.02  # CAPS spatial noise std, a fraction of each input's max |value| (Appendix A's 2 %)
    lr_decay_steps: int = 0  # not in the thesis: the actor's and critics' learning rates fall linearly over this many environment steps to agent.lr_decay_to of agent.lr / agent.critic_lr, then stay (0 = constant rates, Table 1)
    lr_decay_to: float = 0.1  # the learning rates' share left at agent.lr_decay_steps
    priority_alpha: float = 0.0  # not in the thesis: prioritised replay (Schaul et al. 2016), transitions drawn with probability proportional to (|TD error| + 1e-6)^this (safefall/learning/replay.py, PriorityReplay); 0 = uniform replay (Table 1)
    priority_beta: float = 0.4  # prioritised replay's importance-sampling exponent: each squared TD error is weighted by (N P(i))^-beta, over the minibatch's largest (Schaul et al.'s start value; 1 = unbiased)


@dataclass
class TrainConfig:
    steps: int = 5000  # environment steps (transitions, summed over parallel falls); a fall task ends at the first episode boundary at or past it, as time_limit_min does, so the last validation and checkpoint see whole episodes
    time_limit_min: Optional[float] = None  # also stop (at an episode boundary) so that the run, its last episode and last validation included, ends by this much wall-clock (reserved as measured: the latest episode and checkpoint, the slowest validation), counted over the whole run across resumes (a 55-minute run resumed for 50 more: 105)
    init_random_steps: int = 1000  # uniformly random actions before the policy acts (Table 1)
    steps_per_batch: int = 10  # control steps per collector batch (x num_envs transitions)
    updates_per_step: float = 1.0  # SAC updates per environment step (Table 1: one)
    log_every_steps: int = 1000  # one-line summary and W&B log interval (environment steps)
    checkpoint_every_steps: int = 2000  # checkpoint interval, taken at the next episode boundary
    metrics_window: int = 100  # episodes in the rolling head-hit rate
    evaluate_at_end: bool = True  # run the nine test cases with the policy's mean action
    validate_every_steps: int = 20000  # score the mean action on validation falls this often (0 = never)
    validation_falls: int = 256  # training-distribution falls the shipped checkpoint is chosen on
    validation_hz: Optional[float] = None  # their control rate (None: env.control_hz, the training rate)
    validation_seed: int = 20240  # their own seed: the same falls for every training seed
    eval_episodes: int = 10  # env=gym: episodes of the policy's mean action at the end
    demos: Optional[str] = None  # not in the thesis: an oracle JSON (python -m safefall.reporting.oracle forward --seed 1 --json F) whose head-safe falls are replayed into a second buffer (safefall/learning/demos.py); None = off
    demo_fraction: float = 0.5  # share of every minibatch drawn from the demonstrations (RLPD's symmetric sampling)
    mirror_fraction: float = 0.0  # not in the thesis: share of every minibatch replaced by its mirror twins, reflected through the pilot's sagittal plane (safefall/simulation/symmetry.py; 0.5 = the buffer's falls and their mirror images alike); forward, backward and any only (a left fall mirrors to a right one); 0 = off
    mirror_average: bool = False  # not in the thesis: validate, select and finally evaluate the policy averaged with its mirror image (controller.mirror_average), so the checkpoint kept is the best of the averaged policies, the controller that ships; the run folder's policy then acts averaged by default. forward, backward and any only; False = the policy alone, as the thesis selects
    init_from: Optional[str] = None  # not in the thesis: start the learner's weights (actor, critics, their targets, temperature, policy average, Adam state) from another run's last checkpoint (its run dir or checkpoints/last.pt); the replay buffer, step counts and validation record start fresh. A curriculum: train direction=forward, then direction=any from it. None = off
    init_actor_from: Optional[str] = None  # not in the thesis: start the actor (and its policy average) from a shipped controller (a folder holding policy.pt, or the file); the critics, temperature and Adam start fresh, so give them train.actor_warmup_steps to learn its values first. Fine-tuning a controller that has no training checkpoint (controllers/any). None = off
    actor_warmup_steps: int = 0  # not in the thesis: for this many environment steps the actor and the temperature do not move (their learning rates are 0) while the critics learn from the actor's own falls, so fresh critics do not drag a loaded actor off what it does; its validations are in the curve but never selected (they score the loaded actor, not the run); 0 = off
    firmware_from_steps: int = 0  # not in the thesis: env.motor's firmware limits (soft_end_deg, speed_limit_radps) act on training and validation falls only from this many environment steps on; before, the motors are bare. A run learns on the bare motors first and is fine-tuned under the limits it ships with, in one run; validations before the switch are in the curve but never selected (they score another env); Eq. 4.2's probe measures the bare motors, so runs that differ only in their limits are the same run until the switch. 0 = the limits from the first step
    probe_cache_dir: Optional[str] = None  # where probe results are cached (default ~/.cache/safefall)
    progress: bool = True  # progress bar


@dataclass
class WandbConfig:
    mode: str = "offline"  # offline (default, no network) | online (sync) | disabled
    project: str = "safefall"
    entity: Optional[str] = None
    group: Optional[str] = None  # default: the multirun's sweep directory name
    tags: list[str] = field(default_factory=list)


@dataclass
class GeneraliseConfig:
    """The sweep of section 4.2 (Figures 5.15/5.16): 72 directions x 8 strengths x 3 arm poses."""
    step_deg: float = 5.0  # fall direction step over 360 deg
    strengths: int = 8  # increasingly hard falls per direction
    tilt_deg: list[float] = field(default_factory=lambda: [2.5, 2.5])  # start, step
    velocity_mps: list[float] = field(default_factory=lambda: [0.25, 0.05])  # start, step
    angular_velocity_radps: list[float] = field(default_factory=lambda: [0.5, 0.1])  # start, step
    arm_poses: list[str] = field(default_factory=lambda: ["mid", "side", "back"])  # T0, T_AS, T_AB arms
    mass_kg: float = 80.0
    batch: int = 0  # falls per batched env in each worker; 0 = all of the worker's falls at once
    workers: int = 0  # processes sharing the sweep; 0 = one per CPU core
    baseline: bool = True  # sweep the baseline too (for its polar plot)


@dataclass
class NoiseConfig:
    draws: int = 20  # independent noise draws per test case (Appendix A used one)
    fraction: float = 0.02  # standard deviation as a fraction of each input's max |value| (Eq. 1)


@dataclass
class RenderConfig:
    case: str = "T0"  # test case to film
    fps: float = 50.0
    width: int = 480
    height: int = 360
    camera: str = "side"  # side | front (cameras of the MJCF)
    filmstrip_s: list[float] = field(default_factory=lambda: [0.0, 0.2, 0.4, 0.6, 0.8, 1.2])


@dataclass
class Config:
    env: Any = MISSING  # EnvConfig (env=fall) or GymEnvConfig (env=gym)
    direction: DirectionConfig = field(default_factory=DirectionConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    task: TaskConfig = field(default_factory=TaskConfig)
    agent: AgentConfig = field(default_factory=AgentConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    wandb: WandbConfig = field(default_factory=WandbConfig)
    seed: int = 0  # seeds the env's generator (fall sampling, mass, noise) and torch
    device: str = "cpu"  # learner device: cpu | cuda | cuda:N (environments always run on the CPU)
    threads: int = 0  # torch threads per job; 0 = the machine's cores divided among parallel jobs
    resume: bool = False  # continue the run in hydra.run.dir from its last checkpoint
    checkpoint: Optional[str] = None  # controller=policy: a run dir, controller folder or policy/ checkpoint file
    cases: Optional[str] = None  # YAML/JSON file of falls to evaluate instead of the nine test cases
    baseline: Optional[str] = "locked"  # controller the evaluation figures compare against (null: none)
    rubric: RubricConfig = field(default_factory=RubricConfig)  # thresholds of the computed E1-E6
    generalise: GeneraliseConfig = field(default_factory=GeneraliseConfig)
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    render: RenderConfig = field(default_factory=RenderConfig)
    summary_dir: Optional[str] = None  # task=summarise: the multirun directory to summarise


def register_configs() -> None:
    cs = ConfigStore.instance()
    cs.store(name="base_config", node=Config)
    cs.store(group="env", name="fall_schema", node=EnvConfig)
    cs.store(group="env", name="gym_schema", node=GymEnvConfig)


def load_run_config(path: str | Path) -> DictConfig:
    """A run's saved ``config.yaml`` on today's schema: keys added since the run was made take
    their defaults and keys a newer schema dropped are left out, so an older run directory or
    shipped controller still loads."""
    saved = OmegaConf.to_container(OmegaConf.load(path), resolve=False)
    env_schema = GymEnvConfig if saved.get("env", {}).get("kind") == "gym" else EnvConfig
    base = OmegaConf.merge(OmegaConf.structured(Config), {"env": OmegaConf.structured(env_schema)})
    return OmegaConf.merge(base, _known_keys(saved, base))


def _known_keys(saved: Any, schema: Any) -> Any:
    """``saved`` without the keys ``schema`` (a structured config) does not have, at every depth."""
    if not isinstance(saved, dict) or not OmegaConf.is_dict(schema):
        return saved
    if OmegaConf.get_type(schema) is dict:  # a free-form mapping: keep everything
        return saved
    known = set(schema.keys())  # includes keys whose value is still MISSING
    return {k: _known_keys(v, schema._get_node(k)) for k, v in saved.items() if k in known}


def as_dataclass(cls: type, node: Any) -> Any:
    """A config group (DictConfig, dict or already the dataclass) as its dataclass, e.g.
    ``as_dataclass(FallsConfig, cfg.env.falls)``; keys the dataclass does not know (an older
    run's) are dropped."""
    if isinstance(node, cls):
        return node
    data = OmegaConf.to_container(node, resolve=True) if OmegaConf.is_config(node) else dict(node)
    names = {f.name for f in fields(cls)}
    return cls(**{k: v for k, v in data.items() if k in names})


def without_firmware(env_cfg: Any) -> DictConfig:
    """A copy of ``env_cfg`` with the firmware limits off (``MotorConfig.FIRMWARE_OFF``): the env of
    a run's falls before ``train.firmware_from_steps``."""
    bare = OmegaConf.create(OmegaConf.to_container(env_cfg, resolve=True))
    if "motor" in bare:
        bare.motor.update(MotorConfig.FIRMWARE_OFF)
    return bare


def fall_sampler(direction: str, env_cfg: Any) -> FallSampler:
    """The training distribution of ``direction`` with every deviation ``env.falls`` switches on,
    mass drawn when ``env.randomise_mass``; validation falls draw from the same one (safefall.reporting.validation)."""
    return FallSampler(direction, as_dataclass(FallsConfig, env_cfg.falls), bool(env_cfg.get("randomise_mass", True)))


def _check_lock(group: str, directions: Any, halfwidth_deg: float | None) -> None:
    """``<group>.lock_directions`` names fall axes and ``<group>.lock_halfwidth_deg`` an angle in (0, 180]; None skips."""
    unknown = [d for d in directions or () if d not in DIRECTIONS]
    if unknown:
        raise ConfigError(f"{group}.lock_directions={list(directions)}: unknown direction(s) {unknown}; "
                          f"valid choices: {list(DIRECTIONS)}")
    if halfwidth_deg is not None and not 0 < halfwidth_deg <= 180:
        raise ConfigError(f"{group}.lock_halfwidth_deg={halfwidth_deg} must be in (0, 180]")


#: A ``controller.route`` target with this prefix is that controller folder's mirror image.
MIRROR_PREFIX = "mirror:"


def split_mirror(target: str) -> tuple[bool, str]:
    """``(True, folder)`` for a route target ``mirror:<folder>``, ``(False, target)`` otherwise."""
    return (True, target[len(MIRROR_PREFIX):]) if target.startswith(MIRROR_PREFIX) else (False, target)


def check_route(route: Any, halfwidth_deg: float | None) -> None:
    """``controller.route`` maps fall axes to ``locked``, ``freed`` or an existing controller folder, and
    ``controller.route_halfwidth_deg`` is an angle in (0, 180]; None skips."""
    if route is not None and not isinstance(route, dict) and not OmegaConf.is_dict(route):
        raise ConfigError(f"controller.route={route!r} must map fall axes to controllers, e.g. "
                          "controller.route={backward:controllers/backward,left:locked}")
    for axis, target in (route or {}).items():
        if axis not in DIRECTIONS:
            raise ConfigError(f"controller.route: unknown direction {axis!r}; valid choices: {list(DIRECTIONS)}")
        mirror, folder = split_mirror(str(target))
        if mirror and folder in BASELINES:
            raise ConfigError(f"controller.route.{axis}={target!r}: {folder} is its own mirror image; "
                              f"{MIRROR_PREFIX!r} takes a run directory / controller folder holding policy.pt")
        if folder not in BASELINES and not Path(folder).exists():
            raise ConfigError(f"controller.route.{axis}={target!r}: no such controller folder; valid choices: "
                              "locked, freed, or a run directory / controller folder holding policy.pt, "
                              f"each folder also as {MIRROR_PREFIX}<folder> (its mirror image)")
    if halfwidth_deg is not None and not 0 < halfwidth_deg <= 180:
        raise ConfigError(f"controller.route_halfwidth_deg={halfwidth_deg} must be in (0, 180]")


def validate(cfg: Any) -> None:
    """Check values that types cannot: choices, signs, ranges. Raises ConfigError naming the key."""
    def choice(key: str, value: Any, valid) -> None:
        if value not in valid:
            raise ConfigError(f"{key}={value!r} is not valid; choose one of {sorted(valid)}")

    def positive(key: str, value: float, strict: bool = True) -> None:
        if value is None or (value <= 0 if strict else value < 0):
            raise ConfigError(f"{key}={value!r} must be {'positive' if strict else 'non-negative'}")

    def interval(key: str, value) -> None:
        if len(value) != 2 or not value[0] <= value[1]:
            raise ConfigError(f"{key}={list(value)!r} must be [low, high] with low <= high")

    if OmegaConf.is_config(cfg):
        missing = sorted(OmegaConf.missing_keys(cfg))
        if missing:
            raise ConfigError(f"missing value for {', '.join(missing)} (set it on the command line, e.g. "
                              f"{missing[0]}=..., or in its conf/ group file)")
    choice("direction.name", cfg.direction.name, DIRECTION_CHOICES)
    choice("controller.name", cfg.controller.name, CONTROLLERS)
    choice("task.name", cfg.task.name, TASKS)
    choice("wandb.mode", cfg.wandb.mode, WANDB_MODES)
    choice("agent.loss", cfg.agent.loss, SAC_LOSSES)
    choice("agent.version", cfg.agent.version, SAC_VERSIONS)
    choice("agent.alpha_scale", cfg.agent.alpha_scale, ALPHA_SCALES)
    choice("agent.update_order", cfg.agent.update_order, UPDATE_ORDERS)
    if cfg.agent.critic_lr is not None:
        positive("agent.critic_lr", cfg.agent.critic_lr)
    a, t = cfg.agent, cfg.train
    for key in ("hidden_layers", "hidden_units", "lr", "alpha_lr", "alpha_init", "buffer_size", "batch_size"):
        positive(f"agent.{key}", a[key])
    positive("agent.tau", a.tau)
    if not 0 <= a.gamma <= 1:
        raise ConfigError(f"agent.gamma={a.gamma!r} must be in [0, 1]")
    if not 0 <= a.rewrite_lambda <= 1:
        raise ConfigError(f"agent.rewrite_lambda={a.rewrite_lambda!r} must be in [0, 1]")
    positive("agent.rewrite_horizon", a.rewrite_horizon, strict=False)
    positive("agent.n_step", a.n_step)
    if not 0 <= a.policy_average_tau <= 1:
        raise ConfigError(f"agent.policy_average_tau={a.policy_average_tau!r} must be in [0, 1] (0 = off)")
    for key in ("caps_temporal", "caps_spatial", "caps_sigma", "lr_decay_steps"):
        positive(f"agent.{key}", a[key], strict=False)
    if not 0 < a.lr_decay_to <= 1:
        raise ConfigError(f"agent.lr_decay_to={a.lr_decay_to!r} must be in (0, 1] (the learning rates' share left "
                          "at agent.lr_decay_steps)")
    if not 0 <= a.priority_alpha <= 1 or not 0 <= a.priority_beta <= 1:
        raise ConfigError(f"agent.priority_alpha={a.priority_alpha!r} and agent.priority_beta={a.priority_beta!r} must "
                          "be in [0, 1] (priority_alpha 0 = uniform replay, as Table 1)")
    if (a.caps_temporal > 0 or a.caps_spatial > 0) and a.loss != "fused":
        raise ConfigError(f"agent.caps_temporal / agent.caps_spatial need agent.loss=fused (got agent.loss={a.loss!r}): "
                          "TorchRL's SACLoss and the manual loss have no smoothness term")
    if a.loss == "manual":
        unsupported = {"agent.critic_layer_norm=true": a.critic_layer_norm,
                       "agent.update_order=sequential": a.update_order == "sequential", "agent.compile=true": a.compile}
        named = [k for k, on in unsupported.items() if on]
        if named:
            raise ConfigError(f"agent.loss=manual writes the joint update of plain ReLU MLPs by hand and does not take "
                              f"{', '.join(named)}; use agent.loss=fused for it")
    if a.loss == "crossq":
        conflicts = {"agent.version=v1": a.version == "v1", "agent.critic_layer_norm=true": a.critic_layer_norm,
                     "agent.compile=true": a.compile, "agent.update_order=sequential": a.update_order == "sequential"}
        named = [k for k, on in conflicts.items() if on]
        if named:
            raise ConfigError(f"agent.loss=crossq (batch-renormalised critics, no target networks) does not take "
                              f"{', '.join(named)}; it needs agent.version=v2, the joint update and no LayerNorm")
        positive("agent.crossq_renorm_warmup", a.crossq_renorm_warmup, strict=False)
    if not 0 <= a.adam_beta1 < 1:
        raise ConfigError(f"agent.adam_beta1={a.adam_beta1!r} must be in [0, 1)")
    if a.caps_temporal > 0 and a.n_step > 1:
        raise ConfigError(f"agent.caps_temporal needs agent.n_step=1 (got agent.n_step={a.n_step}): with n-step "
                          "transitions the stored next state lies n control steps on, not one")
    if a.batch_size % 2:
        raise ConfigError(f"agent.batch_size={a.batch_size} must be even (each of the two Q-nets trains on half)")
    if a.batch_size > a.buffer_size:
        raise ConfigError(f"agent.batch_size={a.batch_size} exceeds agent.buffer_size={a.buffer_size}")
    for key in ("steps", "steps_per_batch", "updates_per_step", "log_every_steps", "checkpoint_every_steps",
                "metrics_window"):
        positive(f"train.{key}", t[key])
    positive("train.init_random_steps", t.init_random_steps, strict=False)
    if t.time_limit_min is not None:
        positive("train.time_limit_min", t.time_limit_min)
    positive("train.validate_every_steps", t.validate_every_steps, strict=False)
    positive("train.validation_falls", t.validation_falls)
    if t.get("demos"):
        if cfg.env.kind != "fall":
            raise ConfigError("train.demos replays oracle falls; it works with env=fall only (leave it unset with env=gym)")
        if not 0.0 < t.demo_fraction < 1.0:
            raise ConfigError(f"train.demo_fraction={t.demo_fraction} must be in (0, 1)")
        if cfg.env.setpoint.enabled:
            raise ConfigError("train.demos replays the oracle's motor torque commands; with env.setpoint.enabled the "
                              "actions are target angles: leave one of them off")
        if not Path(t.demos).is_file():
            raise ConfigError(f"train.demos={t.demos}: file not found (write one with python -m "
                              f"safefall.reporting.oracle {cfg.direction.name} --seed 1 --json FILE)")
        if a.priority_alpha > 0:
            raise ConfigError("train.demos mixes two buffers in every minibatch; prioritised replay "
                              "(agent.priority_alpha > 0) would weight only one of them: use one or the other")
    if t.get("mirror_fraction", 0.0):
        if not 0.0 < t.mirror_fraction <= 1.0:
            raise ConfigError(f"train.mirror_fraction={t.mirror_fraction} must be in [0, 1] (0 = off)")
        if cfg.env.kind != "fall":
            raise ConfigError("train.mirror_fraction reflects the pilot's falls; it works with env=fall only")
        if cfg.direction.name not in MIRROR_INVARIANT:
            raise ConfigError(f"train.mirror_fraction reflects a {cfg.direction.name} fall into a "
                              f"{'right' if cfg.direction.name == 'left' else 'left'} one, off the training "
                              f"distribution; valid directions with it: {list(MIRROR_INVARIANT)}")
    if t.get("mirror_average", False):
        if cfg.env.kind != "fall":
            raise ConfigError("train.mirror_average validates the policy on mirrored falls; it works with env=fall only")
        if cfg.direction.name not in MIRROR_INVARIANT:
            raise ConfigError(f"train.mirror_average would act on the mirror images of {cfg.direction.name} falls, "
                              f"which training never sees; valid directions with it: {list(MIRROR_INVARIANT)}")
    if t.get("init_actor_from") and cfg.task.name == "train" and not cfg.resume:
        if t.get("init_from"):
            raise ConfigError("train.init_from (a run's whole learner) and train.init_actor_from (a controller's actor "
                              "alone) both start the actor: give one of them")
        if not policy_file(t.init_actor_from).is_file():
            raise ConfigError(f"train.init_actor_from={t.init_actor_from}: no policy.pt there (give a controller "
                              "folder such as controllers/any, a run directory, or the policy.pt file)")
    if t.get("init_from") and cfg.task.name == "train" and not cfg.resume:
        found = training_checkpoint(t.init_from)
        if not found.is_file():
            raise ConfigError(f"train.init_from={t.init_from}: no training checkpoint at {found} (give a run "
                              "directory that holds checkpoints/last.pt, or the .pt file itself)")
    positive("train.actor_warmup_steps", t.get("actor_warmup_steps", 0), strict=False)
    positive("train.firmware_from_steps", t.get("firmware_from_steps", 0), strict=False)
    if t.get("firmware_from_steps", 0) and not as_dataclass(MotorConfig, cfg.env.get("motor", {})).has_firmware:
        raise ConfigError(f"train.firmware_from_steps={t.firmware_from_steps} switches on firmware limits, but "
                          "env.motor has none: set env.motor.soft_end_deg and/or env.motor.speed_limit_radps")
    if t.validation_hz is not None:
        positive("train.validation_hz", t.validation_hz)
    if cfg.task.name == "evaluate" and cfg.controller.name == "policy" and not cfg.checkpoint:
        raise ConfigError("controller=policy needs checkpoint=PATH (a run directory, a controller folder "
                          "or a policy.pt / checkpoint file)")
    positive("threads", cfg.threads, strict=False)
    if cfg.get("baseline") is not None:
        choice("baseline", cfg.baseline, ("locked", "freed"))
    positive("task.series_hz", cfg.task.series_hz)
    positive("generalise.step_deg", cfg.generalise.step_deg)
    positive("generalise.strengths", cfg.generalise.strengths)
    positive("generalise.batch", cfg.generalise.batch, strict=False)
    positive("generalise.workers", cfg.generalise.workers, strict=False)
    for pose in cfg.generalise.arm_poses:
        choice("generalise.arm_poses[]", pose, ("mid", "side", "back"))
    positive("noise.draws", cfg.noise.draws)
    positive("noise.fraction", cfg.noise.fraction)
    positive("render.fps", cfg.render.fps)
    if cfg.task.name == "summarise" and not cfg.summary_dir:
        raise ConfigError("task=summarise needs summary_dir=DIR (a multirun directory holding results.json files)")
    if cfg.task.name in ("generalise", "noise", "render") and cfg.controller.name == "policy" and not cfg.checkpoint:
        raise ConfigError(f"task={cfg.task.name} controller=policy needs checkpoint=PATH")
    if cfg.controller.get("mirror_average", False) and cfg.controller.name != "policy":
        raise ConfigError(f"controller.mirror_average averages a trained policy with its mirror image; "
                          f"controller={cfg.controller.name} has none (use controller=policy checkpoint=PATH)")
    positive("controller.stiffness", cfg.controller.stiffness, strict=False)
    positive("controller.damping", cfg.controller.damping, strict=False)
    if cfg.controller.get("lock_directions") is not None and cfg.controller.name != "policy":
        raise ConfigError(f"controller.lock_directions hands the falls away from those axes to a trained policy; "
                          f"controller={cfg.controller.name} has none (use controller=policy checkpoint=PATH)")
    _check_lock("controller", cfg.controller.get("lock_directions"), cfg.controller.get("lock_halfwidth_deg"))
    check_route(cfg.controller.get("route"), cfg.controller.get("route_halfwidth_deg"))
    positive("task.control_hz", cfg.task.control_hz)
    positive("task.substeps", cfg.task.substeps)
    if cfg.device not in ("cpu", "cuda") and not str(cfg.device).startswith("cuda:"):
        raise ConfigError(f"device={cfg.device!r} is not valid; choose cpu, cuda or cuda:N")
    e = cfg.env
    if e.kind == "gym":
        positive("env.num_envs", e.num_envs)
        positive("env.probe_steps", e.probe_steps)
        return
    positive("env.num_envs", e.num_envs)
    positive("env.control_hz", e.control_hz)
    positive("env.substeps", e.substeps)
    positive("env.episode_s", e.episode_s)
    positive("env.lowpass_cutoff_hz", e.lowpass_cutoff_hz)
    positive("env.input_noise", e.input_noise, strict=False)
    positive("env.probe_steps", e.probe_steps)
    positive("env.probe_envs", e.probe_envs)
    positive("env.contact_force_threshold_n", e.contact_force_threshold_n, strict=False)
    for f in fields(RewardWeights):  # weights and c_h: their signs live in reward.py
        if f.type not in (bool, "bool"):
            positive(f"env.reward.{f.name}", getattr(e.reward, f.name), strict=False)
    if e.reward.get("joint_speed_with_firmware", False) and not as_dataclass(MotorConfig, e.get("motor", {})).has_firmware:
        raise ConfigError("env.reward.joint_speed_with_firmware=true charges the joint-speed cost only while firmware "
                          "limits are on, but env.motor has none, so it would never charge: set "
                          "env.motor.soft_end_deg and/or env.motor.speed_limit_radps, or leave it false")
    positive("env.physics.solver_iterations", e.physics.solver_iterations)
    positive("env.physics.cocontraction_stiffness", e.physics.cocontraction_stiffness, strict=False)
    positive("env.physics.cocontraction_damping", e.physics.cocontraction_damping, strict=False)
    for name in ("contact", "limit"):
        if len(e.physics[f"{name}_solref"]) != 2:
            raise ConfigError(f"env.physics.{name}_solref needs 2 numbers, got {list(e.physics[f'{name}_solref'])}")
        if len(e.physics[f"{name}_solimp"]) != 5:
            raise ConfigError(f"env.physics.{name}_solimp needs 5 numbers, got {list(e.physics[f'{name}_solimp'])}")
    positive("env.actuation_delay_ms", e.actuation_delay_ms, strict=False)
    for name, hz, substeps in (("env", e.control_hz, e.substeps), ("task", cfg.task.control_hz, cfg.task.substeps)):
        step_ms = 1e3 / (hz * substeps)
        if abs(e.actuation_delay_ms / step_ms - round(e.actuation_delay_ms / step_ms)) > 1e-6:
            raise ConfigError(f"env.actuation_delay_ms={e.actuation_delay_ms} is not a whole number of {name}'s "
                              f"physics steps ({step_ms:g} ms); choose a multiple of {step_ms:g} ms")
    positive("env.output_noise", e.output_noise, strict=False)
    positive("env.hold_residual", e.hold_residual, strict=False)
    positive("env.rest_hold_dwell_s", e.rest_hold_dwell_s, strict=False)
    _check_lock("env", e.lock_directions, e.lock_halfwidth_deg)
    if not 0 < e.rest_hold_speed_mps < e.rest_hold_fallen_mps:
        raise ConfigError(f"env.rest_hold_speed_mps={e.rest_hold_speed_mps} must be positive and below "
                          f"env.rest_hold_fallen_mps={e.rest_hold_fallen_mps}")
    positive("env.motor.no_load_speed_radps", e.motor.no_load_speed_radps)
    narrowest = min(hi - lo for lo, hi in joint_ranges_deg(ACTUATED_JOINTS).values())  # deg: set-point margins
    if e.motor.speed_limit_radps is not None:
        positive("env.motor.speed_limit_radps", e.motor.speed_limit_radps)
        if e.motor.speed_limit_band_radps >= e.motor.speed_limit_radps:
            raise ConfigError(f"env.motor.speed_limit_band_radps={e.motor.speed_limit_band_radps} must be below "
                              f"env.motor.speed_limit_radps={e.motor.speed_limit_radps}: the drive fades over the band below the limit")
    positive("env.motor.speed_limit_band_radps", e.motor.speed_limit_band_radps, strict=False)
    positive("env.motor.limit_stiffness_nm_per_rad", e.motor.limit_stiffness_nm_per_rad, strict=False)
    positive("env.motor.limit_damping_nms_per_rad", e.motor.limit_damping_nms_per_rad, strict=False)
    # the firmware limits against each joint's range: the firmware's own checks (safefall/simulation/actuation.py), at
    # start-up; the env builds FirmwareLimits whatever is set, so every env.motor value it refuses is refused here
    ranges = np.radians(list(joint_ranges_deg(ACTUATED_JOINTS).values()))
    try:
        FirmwareLimits(1, ranges, np.ones(len(ACTUATED_JOINTS)), as_dataclass(MotorConfig, e.motor))
    except ValueError as err:
        raise ConfigError(str(err)) from None
    sp = e.setpoint
    positive("env.setpoint.margin_deg", sp.margin_deg, strict=False)
    if sp.margin_deg * 2 >= narrowest:
        raise ConfigError(f"env.setpoint.margin_deg={sp.margin_deg} leaves no target range: it must be below "
                          f"{narrowest / 2:g} deg, half the narrowest actuated joint's range")
    positive("env.setpoint.stiffness_nm_per_rad", sp.stiffness_nm_per_rad)
    positive("env.setpoint.damping_nms_per_rad", sp.damping_nms_per_rad, strict=False)
    if sp.max_rate_radps is not None:
        positive("env.setpoint.max_rate_radps", sp.max_rate_radps)
    if sp.enabled and e.hold_residual > 0:
        raise ConfigError(f"env.setpoint.enabled and env.hold_residual={e.hold_residual} exclude each other: a residual "
                          "adds to a torque action, a set-point is a target angle; set env.hold_residual=0 or "
                          "env.setpoint.enabled=false")
    for key in ("tilt_deg", "velocity_mps", "angular_velocity_radps", "mass_kg"):
        interval(f"env.falls.{key}", e.falls[key])
    positive("env.falls.mass_kg[0]", e.falls.mass_kg[0])
    positive("env.falls.direction_halfwidth_deg", e.falls.direction_halfwidth_deg, strict=False)
    positive("env.falls.jitter", e.falls.jitter, strict=False)
    positive("env.falls.pelvis_height_m", e.falls.pelvis_height_m)
    for key in MIX_FRACTIONS:
        if not 0.0 <= e.falls[key] <= 1.0:
            raise ConfigError(f"env.falls.{key}={e.falls[key]} must be in [0, 1]")
    positive("env.falls.named_arms_jitter_deg", e.falls.named_arms_jitter_deg, strict=False)
    positive("env.falls.strength_curriculum_steps", e.falls.get("strength_curriculum_steps", 0), strict=False)
    if not 0.0 < e.falls.get("strength_curriculum_start", 0.25) <= 1.0:
        raise ConfigError(f"env.falls.strength_curriculum_start={e.falls.strength_curriculum_start} must be in (0, 1] "
                          "(the share of each strength range the curriculum's first falls draw from)")
