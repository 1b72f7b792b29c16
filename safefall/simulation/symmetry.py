"""Left-right mirror symmetry of the pilot and the exoskeleton (not in the thesis).

The MJCF model is symmetric about its sagittal (x-z) plane: every ``*_right`` body, joint, geom
and IMU has a ``*_left`` partner at the mirrored place. Reflect a fall through that plane
(y -> -y) and the reflected motion is again a fall of the same model: a fall in direction theta
with arm pose q becomes one in direction -theta with the mirrored arm pose (:func:`mirror_fall`),
and the 4.1.2 ranges map onto themselves, so the full circle (``direction=any``), forward and
backward are mirror-invariant training distributions (left and right map onto each other).

Every reward term of 4.1.3 (impacts, energy, head height, actuation cost) is invariant under the
reflection, so a stored transition (o, a, r, o') has a mirror twin (M_o o, M_a a, r, M_o o') that
the same physics would produce. ``train.mirror_fraction`` (off by default) trains on those twins
(:class:`~safefall.learning.replay.MirrorAugmentation`), the symmetry augmentation of
Abdolhosseini et al. (2019) and Mittal et al. (2024) for legged robots. Augmentation does not make
the learned policy mirror-equivariant; :class:`MirrorAveraged` does, at test time
(``controller.mirror_average``): it acts with the mean of the policy and its mirror image.
:class:`Mirrored` acts as the mirror image alone, so a policy trained on left falls drives right
ones (``controller.route``'s ``mirror:`` targets).

The maps are signed permutations derived from the compiled model, not written by hand:

* a hinge with axis a in its body frame (all body frames are aligned in the model's rest pose)
  turns, reflected, about -R a by the same angle, R = diag(1, -1, 1); its partner's angle is
  therefore the joint's angle times ``-(R a) . a_partner``, which must be +-1 (checked);
* an IMU reads polar vectors (accelerometer, velocimeter, gravity) as R v and the angular
  velocity (a pseudovector) as -R w, at the partner site.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Sequence

import mujoco
import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase

from safefall.simulation.falls import FallSpec
from safefall.simulation.model import ACTUATED_JOINTS, COCONTRACTED_JOINTS, IMU_SITES, Humanoid

#: Directions whose training falls the reflection maps onto themselves (left and right swap).
MIRROR_INVARIANT: tuple[str, ...] = ("forward", "backward", "any")
#: The reflection y -> -y through the sagittal plane.
_REFLECT = np.array([1.0, -1.0, 1.0])
#: How each IMU quantity transforms under the reflection: polar vectors R v, the gyro -R w.
_IMU_SIGN = {"accel": _REFLECT, "gyro": -_REFLECT, "velocity": _REFLECT, "gravity": _REFLECT}


def partner(name: str) -> str:
    """The mirror partner's name: ``*_right`` <-> ``*_left``; a midline name is its own partner."""
    for a, b in (("_right", "_left"), ("_left", "_right")):
        if name.endswith(a):
            return name[: -len(a)] + b
    return name


def joint_mirror(model: mujoco.MjModel, joints: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """(index, sign) such that the mirrored angles are ``q[index] * sign`` (see the module docstring)."""
    names = list(joints)
    index, sign = np.empty(len(names), dtype=np.int64), np.empty(len(names))
    for i, name in enumerate(names):
        other = partner(name)
        if other not in names:
            raise ValueError(f"joint {name!r} has no mirror partner {other!r} among {names}")
        a = model.jnt_axis[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)]
        b = model.jnt_axis[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, other)]
        s = -float(np.dot(_REFLECT * a, b))
        if not np.isclose(abs(s), 1.0, atol=1e-6):
            raise ValueError(f"joints {name!r} and {other!r} are not mirror images (axes {a} and {b})")
        # the angle of joint i in the mirrored fall is the partner's angle in this one, times s
        index[i], sign[i] = names.index(other), np.sign(s)
    return index, sign


@dataclass(frozen=True)
class SignedPermutation:
    """``x -> x[..., index] * sign``: a mirror map on the last dimension, its own inverse."""

    index: torch.Tensor
    sign: torch.Tensor

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        sign, index = self.sign, self.index
        if sign.dtype != x.dtype or sign.device != x.device:
            sign, index = sign.to(device=x.device, dtype=x.dtype), index.to(x.device)
        return torch.index_select(x, -1, index) * sign  # index_select: 6x fancy indexing's speed


def _signed(parts: list[tuple[np.ndarray, np.ndarray]]) -> SignedPermutation:
    index, sign, offset = [], [], 0
    for idx, sgn in parts:
        index.append(idx + offset)
        sign.append(sgn)
        offset += len(idx)
    return SignedPermutation(torch.as_tensor(np.concatenate(index)), torch.as_tensor(np.concatenate(sign),
                                                                                      dtype=torch.float32))


def action_mirror(humanoid: Humanoid) -> SignedPermutation:
    """The mirror map of the 8 motor commands (ACTUATED_JOINTS order)."""
    return _signed([joint_mirror(humanoid.model, ACTUATED_JOINTS)])


def observation_mirror(humanoid: Humanoid, keys: Sequence[str]) -> SignedPermutation:
    """The mirror map of the policy's input vector, built from ``keys`` in ObservationAssembly's
    order (``policy_observation_keys``): joint readings by :func:`joint_mirror`, IMU readings by
    site partner and vector type, the mass unchanged."""
    actuated = joint_mirror(humanoid.model, ACTUATED_JOINTS)
    site_index = np.array([IMU_SITES.index(partner(s)) for s in IMU_SITES])
    imu_index = (3 * site_index[:, None] + np.arange(3)).reshape(-1)
    parts = []
    for key in keys:
        if key in ("actuator_pos", "actuator_vel", "actuator_torque"):
            parts.append(actuated)
        elif key == "arm_pos":
            parts.append(joint_mirror(humanoid.model, COCONTRACTED_JOINTS))
        elif key == "mass":
            parts.append((np.zeros(1, dtype=np.int64), np.ones(1)))
        elif key.startswith("imu_") and key[4:] in _IMU_SIGN:
            parts.append((imu_index, np.tile(_IMU_SIGN[key[4:]], len(IMU_SITES))))
        else:
            raise ValueError(f"no mirror map for observation {key!r}")
    return _signed(parts)


def mirror_fall(spec: FallSpec, model: mujoco.MjModel) -> FallSpec:
    """The fall reflected through the sagittal plane: direction -theta, arms mirrored."""
    index, sign = joint_mirror(model, COCONTRACTED_JOINTS)
    arms = {COCONTRACTED_JOINTS[i]: float(sign[i] * spec.arms[COCONTRACTED_JOINTS[index[i]]])
            for i in range(len(COCONTRACTED_JOINTS)) if COCONTRACTED_JOINTS[index[i]] in spec.arms}
    return replace(spec, name=f"{spec.name} mirrored", direction_deg=-spec.direction_deg, arms=arms)


class _MirrorWrapper(TensorDictModuleBase):
    """A policy with the mirror maps of its inputs and commands (the two test-time wrappers below)."""

    def __init__(self, policy, observation_mirror: SignedPermutation, action_mirror: SignedPermutation,
                 observation_key: str = "observation", action_key: str = "action") -> None:
        super().__init__()
        self.policy, self.observation_mirror, self.action_mirror = policy, observation_mirror, action_mirror
        self.in_keys, self.out_keys = [observation_key], [action_key]


class MirrorAveraged(_MirrorWrapper):
    """The policy made mirror-equivariant at test time (not in the thesis):
    ``a(o) = (pi(o) + M_a pi(M_o o)) / 2``.

    Because ``M_o`` and ``M_a`` are their own inverses, ``a(M_o o) = M_a a(o)`` holds exactly: the
    mirrored fall gets the mirrored commands and the same outcome, which a policy trained with
    ``train.mirror_fraction`` only approximates (it still treats left and right differently).
    Averaging two tanh-squashed commands stays within the motors' [-1, 1]. Meaningful for
    policies trained on a mirror-invariant distribution (``MIRROR_INVARIANT``): a left-trained
    policy never saw the mirrored (right) inputs. Both inputs go through ``policy`` as one batch."""

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        (obs_key,), (act_key,) = self.in_keys, self.out_keys
        obs = tensordict.get(obs_key)
        pair = TensorDict({obs_key: torch.stack([obs, self.observation_mirror(obs)])},
                          batch_size=[2, *tensordict.batch_size], device=obs.device)
        action = self.policy(pair).get(act_key)
        return tensordict.set(act_key, 0.5 * (action[0] + self.action_mirror(action[1])))


def mirror_averaged(policy, humanoid: Humanoid, observation_keys: Sequence[str]) -> MirrorAveraged:
    """:class:`MirrorAveraged` of ``policy`` with the maps of ``humanoid`` and its input ``observation_keys``."""
    return MirrorAveraged(policy, observation_mirror(humanoid, observation_keys), action_mirror(humanoid))


class Mirrored(_MirrorWrapper):
    """The policy's mirror image (not in the thesis): ``a(o) = M_a pi(M_o o)``.

    A right fall reflected through the sagittal plane is a left fall, so a policy trained on left
    falls drives right ones this way exactly as it drives their left twins: one sideways controller
    serves both sides of a fall state machine (``controller.route``'s ``mirror:`` targets). Unlike
    :class:`MirrorAveraged` it asks nothing of the training distribution; the mirrored falls are the
    ones the policy saw."""

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        (obs_key,), (act_key,) = self.in_keys, self.out_keys
        obs = tensordict.get(obs_key)
        reflected = TensorDict({obs_key: self.observation_mirror(obs)}, batch_size=tensordict.batch_size, device=obs.device)
        return tensordict.set(act_key, self.action_mirror(self.policy(reflected).get(act_key)))


def mirrored(policy, humanoid: Humanoid, observation_keys: Sequence[str]) -> Mirrored:
    """:class:`Mirrored` of ``policy`` with the maps of ``humanoid`` and its input ``observation_keys``."""
    return Mirrored(policy, observation_mirror(humanoid, observation_keys), action_mirror(humanoid))
