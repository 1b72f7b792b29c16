"""safefall's SAC v2 update computes the textbook's (Haarnoja et al. 2018b) losses and gradients.

The textbook is ``benchmarks/learner_vs_reference.py``'s plain-PyTorch SAC, the one safefall is
benchmarked against on Gymnasium tasks. Given the same weights, batch and Gaussian noise, the
TorchRL loss behind ``env=gym`` must give the same gradient on every weight and on log alpha: if the learner trails the reference, the cause is elsewhere (data, schedule, evaluation).
"""

import importlib.util
from pathlib import Path

import pytest
import torch
import torch.distributions.normal as normal_module
from omegaconf import OmegaConf
from tensordict import TensorDict
from torchrl.data import Bounded

from safefall.config import AgentConfig
from safefall.learning.agent import make_loss_module, make_optimizer, make_sac_agent
from safefall.learning.train import LOSSES, make_update

OBS, ACT, N = 11, 3, 64


def _reference_module():
    path = Path(__file__).resolve().parents[1] / "benchmarks" / "learner_vs_reference.py"
    spec = importlib.util.spec_from_file_location("learner_vs_reference", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _copy_mlp(stacked_or_params, i, net: torch.nn.Sequential, prefix) -> None:
    with torch.no_grad():
        for name, param in net.named_parameters():
            source = stacked_or_params[(*prefix, *name.split("."))]
            param.copy_(source[i] if i is not None else source)


def _pair(joint: bool, **agent):
    """safefall's v2 loss (as env=gym builds it) and the reference on the same weights."""
    torch.manual_seed(0)
    cfg = OmegaConf.structured(AgentConfig(hidden_units=32, version="v2", input_scaled_init=False, **agent))
    actor, q, v = make_sac_agent(Bounded(-1, 1, shape=(ACT,)), torch.ones(OBS), cfg)
    loss, target_update = make_loss_module(actor, q, v, cfg, ACT, -1.0)
    ref = _reference_module().ReferenceSAC(OBS, ACT, -torch.ones(ACT).numpy(), torch.ones(ACT).numpy(),
                                           joint=joint, width=32)
    _copy_mlp(loss.actor_network_params, None, ref.actor, ("module", "0", "module", "0"))
    for i in range(2):
        _copy_mlp(loss.qvalue_network_params, i, ref.q[i], ("module", "mlp"))
        _copy_mlp(loss.target_qvalue_network_params, i, ref.q_target[i], ("module", "mlp"))
    with torch.no_grad():
        ref.log_alpha.copy_(loss.log_alpha.detach().reshape(1))
    return loss, ref, cfg, target_update


@pytest.fixture
def pair():
    loss, ref, _, _ = _pair(joint=True)
    return loss, ref


def _batch(terminated: torch.Tensor) -> TensorDict:
    g = torch.Generator().manual_seed(1)
    return TensorDict({"observation": torch.randn(N, OBS, generator=g), "action": torch.rand(N, ACT, generator=g) * 2 - 1,
                       ("next", "observation"): torch.randn(N, OBS, generator=g),
                       ("next", "reward"): torch.randn(N, 1, generator=g),
                       ("next", "done"): terminated.clone(), ("next", "terminated"): terminated.clone()}, [N])


def _reference_gradients(ref, batch) -> None:
    """One reference update, in the order it was built with (``joint`` or critics first):
    afterwards each weight's ``.grad`` holds the gradient it stepped along."""
    ref.update(batch["observation"], batch["action"], batch["next", "reward"].squeeze(-1),
               batch["next", "observation"], batch["next", "terminated"].squeeze(-1).float())


def _noise(monkeypatch):
    """Both sides draw the Gaussian noise of their two policy samples (next state, then state)
    from the same two tensors; returns the two lists, empty once both sides drew both."""
    g = torch.Generator().manual_seed(2)
    eps_next, eps_now = torch.randn(N, ACT, generator=g), torch.randn(N, ACT, generator=g)
    ours_draws, theirs_draws = [eps_next, eps_now], [eps_next, eps_now]
    monkeypatch.setattr(normal_module, "_standard_normal", lambda shape, dtype, device: ours_draws.pop(0).reshape(shape))
    monkeypatch.setattr(torch, "randn_like", lambda x: theirs_draws.pop(0))
    return ours_draws, theirs_draws


@pytest.mark.parametrize("terminal_share", [0.0, 0.5])
def test_safefall_sac_v2_steps_along_the_reference_gradients(pair, monkeypatch, terminal_share):
    loss, ref = pair
    terminated = (torch.arange(N) < int(terminal_share * N)).reshape(N, 1)
    batch = _batch(terminated)
    ours_draws, theirs_draws = _noise(monkeypatch)
    ours = loss(batch.clone())
    sum(ours[k] for k in LOSSES if k in ours.keys()).backward()
    _reference_gradients(ref, batch)
    assert not ours_draws and not theirs_draws, "a side drew a different number of policy samples"

    actor_grads = loss.actor_network_params.grad
    for name, param in ref.actor.named_parameters():
        assert torch.allclose(actor_grads[("module", "0", "module", "0", *name.split("."))], param.grad,
                              rtol=1e-3, atol=1e-6), f"actor {name}"
    q_grads = loss.qvalue_network_params.grad
    for i, net in enumerate(ref.q):
        for name, param in net.named_parameters():
            assert torch.allclose(q_grads[("module", "mlp", *name.split("."))][i], param.grad,
                                  rtol=1e-3, atol=1e-6), f"Q{i} {name}"
    assert float(loss.log_alpha.grad) == pytest.approx(float(ref.log_alpha.grad), rel=1e-4)


def test_sequential_update_order_is_the_textbooks_critics_first_update(monkeypatch):
    """``agent.update_order=sequential``: the critics step, then the actor's and alpha's losses
    read the stepped critics, as the reference's own (non-joint) update does. After one update of
    each, the Q-nets hold the same weights and the actor and log alpha the same gradients; both
    depend on the order (the joint update's actor gradient reads the critics before their step)."""
    loss, ref, cfg, target_update = _pair(joint=False, update_order="sequential", lr=3e-4, critic_lr=1e-3)
    update = make_update(loss, make_optimizer(loss, cfg), target_update, order="sequential")
    batch = _batch(torch.zeros(N, 1, dtype=torch.bool))
    ours_draws, theirs_draws = _noise(monkeypatch)
    update(batch.clone())
    _reference_gradients(ref, batch)
    assert not ours_draws and not theirs_draws, "a side drew a different number of policy samples"

    q_params = loss.qvalue_network_params
    for i, net in enumerate(ref.q):
        for name, param in net.named_parameters():
            assert torch.allclose(q_params[("module", "mlp", *name.split("."))][i], param, atol=1e-6), f"Q{i} {name}"
    actor_grads = loss.actor_network_params.grad
    for name, param in ref.actor.named_parameters():
        assert torch.allclose(actor_grads[("module", "0", "module", "0", *name.split("."))], param.grad,
                              rtol=1e-3, atol=1e-6), f"actor {name}"
    assert float(loss.log_alpha.grad) == pytest.approx(float(ref.log_alpha.grad), rel=1e-4)
