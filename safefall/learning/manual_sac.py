"""SAC with its gradients written out by hand, no autograd: ``agent.loss=manual``.

The fused loss (:mod:`safefall.learning.fused_sac`) still pays autograd for every update: a graph
of a few hundred small nodes, each saved activation and each gradient a fresh tensor. On one CPU
core with 2 x 256 networks that overhead is about half of an update (the matrix products alone are
~0.43x of a bare-PyTorch update, ``benchmarks/update_speed.py``). The networks here are plain ReLU
MLPs, so backpropagation is a handful of matrix products per layer, and this loss does exactly
those: the same objectives (Eq. 3.3-3.9 for v1, the Q targets for v2), the same networks,
parameters, optimiser and Polyak update as ``agent.loss=fused``, the same random draws in the
same order, so a seeded update writes the gradients autograd would (``tests/test_manual_sac.py``).

What it covers is what the fall controllers train with: v1 and v2, n-step targets, the joint
update order, ``agent.normalise_inputs``, prioritised replay's importance weights. LayerNorm
critics, CAPS, the sequential order and ``torch.compile`` need the fused loss;
``make_loss_module`` refuses them here by name.
"""

from __future__ import annotations

import math

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import NormalParamExtractor
from torch import nn

from safefall.learning.agent import InputScale
from safefall.learning.fused_sac import FusedSACLoss
from safefall.learning.replay import STEPS_KEY

_HALF_LOG_2PI = 0.5 * math.log(2 * math.pi)
_LOG2 = math.log(2)
_threshold_backward = torch.ops.aten.threshold_backward


class _Stack:
    """A ReLU MLP read as its affine layers (and the input scale in front, if any), the one shape
    whose backward this module writes out."""

    def __init__(self, net: nn.Module, what: str):
        self.inv_scale: torch.Tensor | None = None
        self.layers: list[nn.Linear] = []
        for m in net.modules():
            if isinstance(m, nn.Linear):
                self.layers.append(m)
            elif isinstance(m, InputScale):
                self.inv_scale = m.inv_scale
            elif not (isinstance(m, (nn.Sequential, nn.ReLU, NormalParamExtractor)) or type(m).__name__ == "_QNet"):
                raise ValueError(f"agent.loss=manual writes the backward of plain ReLU MLPs; the {what} has a "
                                 f"{type(m).__name__} (LayerNorm critics need agent.loss=fused)")

    def forward(self, x: torch.Tensor, first: torch.Tensor | None = None) -> tuple[torch.Tensor, list]:
        """Output and every layer's input (the ReLU outputs, whose sign is the ReLU's mask). With
        ``first``, the first layer's output computed already (:meth:`first_layer`)."""
        if self.inv_scale is not None and x is not None:
            x = x * self.inv_scale
        inputs = [x]
        last = len(self.layers) - 1
        for i, lin in enumerate(self.layers):
            x = first if i == 0 and first is not None else torch.addmm(lin.bias, x, lin.weight.t())
            if i < last:
                x = x.clamp_min_(0.0)
                inputs.append(x)
        return x, inputs

    def first_layer(self, obs: torch.Tensor, action: torch.Tensor, obs_part: torch.Tensor | None = None):
        """A Q-net's first affine layer on (obs, action) as the observation's product plus the
        action's: the observation's part is computed once and serves both the Bellman pass and
        the pass at the policy's action (the same states, the same weights in a joint update)."""
        lin, d = self.layers[0], obs.shape[-1]
        if obs_part is None:
            obs_part = torch.addmm(lin.bias, obs if self.inv_scale is None else obs * self.inv_scale[:d],
                                   lin.weight[:, :d].t())
        action = action if self.inv_scale is None else action * self.inv_scale[d:]
        return torch.addmm(obs_part, action, lin.weight[:, d:].t()), obs_part

    def output(self, x: torch.Tensor) -> torch.Tensor:
        return self.forward(x)[0]

    def backward(self, inputs: list[torch.Tensor], grad: torch.Tensor, *, weights: bool,
                 input_columns: slice | None = None) -> torch.Tensor | None:
        """Back-propagate ``grad`` (d loss / d output). With ``weights`` the layers' gradients are
        written into ``.grad``; with ``input_columns`` the gradient of those input columns (of the
        unscaled input) is returned."""
        for i in range(len(self.layers) - 1, -1, -1):
            lin = self.layers[i]
            if weights:
                _write(lin.weight, torch.mm, grad.t(), inputs[i])
                _write(lin.bias, torch.sum, grad, 0)
            if i > 0:
                grad = _threshold_backward(grad.mm(lin.weight), inputs[i], 0.0)
            elif input_columns is not None:
                grad = grad.mm(lin.weight[:, input_columns])
                return grad if self.inv_scale is None else grad * self.inv_scale[input_columns]
        return None


def _write(param: torch.Tensor, op, *args) -> None:
    """``param.grad = op(*args)``, into the gradient's own storage once it has one (no allocation)."""
    if param.grad is None:
        param.grad = op(*args)
    else:
        op(*args, out=param.grad)


class ManualSACLoss(FusedSACLoss):
    """:class:`FusedSACLoss` whose :meth:`write_gradients` computes the losses and writes every
    parameter's gradient by hand; ``forward`` (autograd) stays, as the reference it is tested on."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        if self.caps_temporal > 0 or self.caps_spatial > 0:
            raise ValueError("agent.loss=manual has no CAPS terms; use agent.loss=fused for agent.caps_*")
        from safefall.learning.agent import LOG_STD_MAX, LOG_STD_MIN

        extractor = self.actor_net[-1]
        self._log_std = (LOG_STD_MIN, LOG_STD_MAX)
        self._scale_lb = float(getattr(extractor, "scale_lb", 0.0))
        # where the clamps of the log std and of the scale's lower bound pass the gradient
        self._raw_lo = max(LOG_STD_MIN, math.log(self._scale_lb)) if self._scale_lb > 0 else LOG_STD_MIN
        self._actor = _Stack(self.actor_net, "actor")
        self._q = [_Stack(self.q1, "Q-network"), _Stack(self.q2, "Q-network")]
        if self.value is None:
            self._q_target = [_Stack(self.q1_target, "Q target"), _Stack(self.q2_target, "Q target")]
        else:
            self._v, self._v_target = _Stack(self.value, "state-value network"), _Stack(self.value_target, "V target")
        self._act = slice(self._actor.layers[0].in_features, None)  # a Q-net's action columns
        self._log_half = float(self._half.log().sum())

    def _policy(self, obs: torch.Tensor, keep: bool):
        """One reparameterised tanh-Gaussian sample (as :meth:`FusedSACLoss.sample`), with what its
        backward needs."""
        out, inputs = self._actor.forward(obs)
        loc, raw = out.chunk(2, -1)
        lo, hi = self._log_std
        scale = raw.clamp(lo, hi).exp().clamp_min_(self._scale_lb)
        eps = torch.randn_like(loc)
        u = loc + scale * eps
        log_prob = (-0.5 * eps.square() - scale.log() - _HALF_LOG_2PI).sum(-1)
        log_prob -= (2 * (_LOG2 - u - nn.functional.softplus(-2 * u))).sum(-1) + self._log_half
        t = torch.tanh(u)
        action = self._mid + self._half * t
        return action, log_prob, (inputs, raw, scale, eps, t) if keep else None

    @torch.no_grad()
    def write_gradients(self, batch: TensorDictBase) -> TensorDictBase:
        """Every loss of one joint update (as ``forward``), and the gradient of their sum written
        into each parameter's ``.grad``; the caller steps the optimiser."""
        obs, action = batch["observation"], batch["action"]
        reward = batch["next", "reward"].squeeze(-1)
        not_terminated = (~batch["next", "terminated"]).squeeze(-1).to(obs.dtype)
        next_obs = batch["next", "observation"]
        n = obs.shape[0]
        alpha = self.log_alpha.detach().exp()
        v2 = self.value is None
        # Q targets (v2), or Eq. 3.4's bootstrap on the Polyak-averaged state value (v1)
        if v2:
            next_action, next_log_prob, _ = self._policy(next_obs, keep=False)
            x = torch.cat([next_obs, next_action], -1)
            bootstrap = torch.min(self._q_target[0].output(x), self._q_target[1].output(x)).squeeze(-1)
            bootstrap -= alpha * next_log_prob
        else:
            bootstrap = self._v_target.output(next_obs).squeeze(-1)
        steps = batch.get(STEPS_KEY, None)
        gamma = self.gamma if steps is None else self.gamma ** steps.squeeze(-1)
        q_target = reward + gamma * not_terminated * bootstrap
        # Eq. 3.3 on both Q-nets (on TorchRL's scale: v2 sums the two errors, v1 halves the sum)
        # (prioritised replay: each squared error times its importance weight, td_error written back)
        weight = 1.0 if v2 else 0.5
        importance = batch.get("priority_weight", None)
        x = torch.cat([obs, action], -1)
        loss_q = torch.zeros((), dtype=obs.dtype)
        obs_parts, td_error = [], None
        for q in self._q:
            first, obs_part = q.first_layer(obs, action)
            obs_parts.append(obs_part)
            value, inputs = q.forward(x, first)
            error = value.squeeze(-1) - q_target
            td_error = error.abs() if td_error is None else torch.maximum(td_error, error.abs())
            weighted = error if importance is None else importance * error
            loss_q += weight * (weighted * error).mean()
            q.backward(inputs, (2 * weight / n) * weighted.unsqueeze(-1), weights=True)
        batch.set("td_error", td_error)
        # one policy sample: Eq. 3.8 through min(Q1, Q2) at it, Eq. 3.5's target (v1), Eq. 3.9
        new_action, log_prob, (a_inputs, raw, scale, eps, t) = self._policy(obs, keep=True)
        (q1, in1), (q2, in2) = [q.forward(None, q.first_layer(obs, new_action, part)[0])
                                for q, part in zip(self._q, obs_parts)]
        min_q = torch.min(q1, q2).squeeze(-1)
        share1 = (torch.sign(q2 - q1) + 1) * 0.5  # d min / d q1, as autograd splits a tie
        d_action = self._q[0].backward(in1, share1 * (-1.0 / n), weights=False, input_columns=self._act)
        d_action += self._q[1].backward(in2, (share1 - 1.0) * (1.0 / n), weights=False, input_columns=self._act)
        # action = mid + half tanh(u), u = loc + scale eps; d log pi / du = 2 tanh(u) (the tanh
        # correction; the Gaussian term's u-dependence cancels its loc- and scale-dependence)
        c = alpha / n
        d_u = d_action * self._half * (1 - t.square()) + (2 * c) * t
        d_scale = d_u * eps - c / scale
        d_raw = d_scale * scale * ((raw >= self._raw_lo) & (raw <= self._log_std[1]))
        self._actor.backward(a_inputs, torch.cat([d_u, d_raw], -1), weights=True)
        loss_actor = (alpha * log_prob - min_q).mean()
        loss_v = torch.zeros((), dtype=obs.dtype)
        if not v2:
            value, inputs = self._v.forward(obs)
            error = value.squeeze(-1) - (min_q - alpha * log_prob)
            loss_v = error.square().mean()
            self._v.backward(inputs, (2.0 / n) * error.unsqueeze(-1), weights=True)
        shifted = log_prob + self.target_entropy
        self.log_alpha.grad = -shifted.mean().reshape(self.log_alpha.shape)
        loss_alpha = -(self.log_alpha.detach() * shifted).mean()
        zero = torch.zeros((), dtype=obs.dtype)
        return TensorDict({"loss_qvalue": loss_q, "loss_value": loss_v, "loss_actor": loss_actor,
                           "loss_smoothness": zero, "loss_alpha": loss_alpha, "alpha": alpha,
                           "entropy": -log_prob.mean()}, [])
