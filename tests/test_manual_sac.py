"""agent.loss=manual: the fused loss's gradients written by hand are autograd's, update after update."""

import pytest
import torch
from omegaconf import OmegaConf
from tensordict import TensorDict
from torchrl.data import Bounded

from safefall.config import AgentConfig, ConfigError, validate
from safefall.learning.agent import make_loss_module, make_optimizer, make_sac_agent
from safefall.learning.replay import STEPS_KEY
from safefall.learning.train import make_update

OBS, ACT = 97, 8


def _loss(kind="manual", scale=None, **kw):
    cfg = OmegaConf.structured(AgentConfig(hidden_units=32, batch_size=16, loss=kind, **kw))
    scale = torch.rand(OBS) * 4 + 0.5 if scale is None else scale
    actor, q, v = make_sac_agent(Bounded(-2, 2, shape=(ACT,)), scale, cfg)
    loss, target = make_loss_module(actor, q, v, cfg, ACT, -0.5, input_scale=scale)
    return loss, target, cfg


def _batch(n=16, steps=False):
    data = {"observation": torch.randn(n, OBS) * 3, "action": torch.rand(n, ACT) * 4 - 2,
            ("next", "observation"): torch.randn(n, OBS) * 3, ("next", "reward"): torch.randn(n, 1),
            ("next", "terminated"): torch.rand(n, 1) < 0.3}
    if steps:
        data[STEPS_KEY] = torch.randint(1, 6, (n, 1)).float()
    return TensorDict(data, [n])


def _autograd_gradients(loss, batch):
    out = loss(batch)
    sum(out[k] for k in ("loss_qvalue", "loss_value", "loss_actor", "loss_alpha")).backward()
    grads = {n: p.grad.clone() for n, p in loss.named_parameters() if p.grad is not None}
    for p in loss.parameters():
        p.grad = None
    return out, grads


@pytest.mark.parametrize("version", ["v1", "v2"])
@pytest.mark.parametrize("normalise", [False, True])
@pytest.mark.parametrize("n_step", [False, True])
def test_hand_written_gradients_equal_autograds(version, normalise, n_step):
    torch.manual_seed(0)
    loss, _, _ = _loss(version=version, normalise_inputs=normalise)
    batch = _batch(steps=n_step)
    torch.manual_seed(1)
    out, reference = _autograd_gradients(loss, batch)
    torch.manual_seed(1)  # the same policy samples, drawn in the same order
    manual = loss.write_gradients(batch)
    for name, p in loss.named_parameters():
        if name in reference:
            assert torch.allclose(p.grad, reference[name], rtol=1e-4, atol=1e-6 * reference[name].abs().max()), name
        else:  # the targets: no gradient either way
            assert p.grad is None, name
    for key in ("loss_qvalue", "loss_value", "loss_actor", "loss_alpha", "entropy", "alpha"):
        assert torch.allclose(manual[key], out[key].detach(), rtol=1e-5, atol=1e-6), key


def test_the_gradient_stops_where_the_log_std_is_clamped():
    torch.manual_seed(0)
    loss, _, _ = _loss(version="v2")
    last = loss._actor.layers[-1]
    with torch.no_grad():  # push every log std far above LOG_STD_MAX: the clamp passes no gradient there
        last.bias[ACT:] = 50.0
    batch = _batch()
    torch.manual_seed(1)
    _, reference = _autograd_gradients(loss, batch)
    torch.manual_seed(1)
    loss.write_gradients(batch)
    name = next(n for n, p in loss.named_parameters() if p is last.bias)
    assert reference[name][ACT:].abs().max() == 0 and last.bias.grad[ACT:].abs().max() == 0
    assert reference[name][:ACT].abs().max() > 0  # the mean still learns
    assert torch.allclose(last.bias.grad, reference[name], rtol=1e-4, atol=1e-7)


def test_manual_and_fused_training_stay_together_for_fifty_updates():
    params = {}
    for kind in ("fused", "manual"):
        torch.manual_seed(0)
        loss, target, cfg = _loss(kind, scale=torch.ones(OBS), version="v2")
        update = make_update(loss, make_optimizer(loss, cfg), target)
        batch = _batch()
        torch.manual_seed(1)
        for _ in range(50):
            logged = update(batch)
        params[kind] = torch.cat([p.detach().flatten() for p in loss.parameters()])
    assert set(logged) >= {"loss_qvalue", "loss_actor", "loss_alpha", "alpha", "entropy"}
    assert torch.allclose(params["manual"], params["fused"], atol=1e-5)


def test_layer_norm_critics_are_refused_by_name():
    with pytest.raises(ValueError, match="LayerNorm.*agent.loss=fused"):
        _loss(critic_layer_norm=True)


@pytest.mark.parametrize("override,named", [({"critic_layer_norm": True}, "agent.critic_layer_norm=true"),
                                            ({"update_order": "sequential"}, "agent.update_order=sequential"),
                                            ({"compile": True}, "agent.compile=true")])
def test_config_validation_names_what_manual_does_not_take(make_cfg, override, named):
    validate(make_cfg("agent.loss=manual"))
    cfg = make_cfg("agent.loss=manual", *[f"agent.{k}={str(v).lower()}" for k, v in override.items()])
    with pytest.raises(ConfigError, match=named.replace(".", r"\.")):
        validate(cfg)


def test_the_sequential_order_is_refused_at_the_update_too():
    loss, target, cfg = _loss()
    with pytest.raises(ValueError, match="update_order=sequential"):
        make_update(loss, make_optimizer(loss, cfg), target, order="sequential")


@pytest.mark.parametrize("version", ["v1", "v2"])
def test_hand_written_gradients_equal_autograds_under_importance_weights(version):
    """Prioritised replay (agent.priority_alpha): each squared TD error weighted by priority_weight,
    by hand as by autograd, and both write the same td_error back into the batch."""
    torch.manual_seed(0)
    loss, _, _ = _loss(version=version)
    batch = _batch().set("priority_weight", torch.rand(16) * 0.9 + 0.1)
    torch.manual_seed(1)
    out, reference = _autograd_gradients(loss, batch)
    td_autograd = batch["td_error"].clone()
    torch.manual_seed(1)
    manual = loss.write_gradients(batch)
    for name, p in loss.named_parameters():
        if name in reference:
            assert torch.allclose(p.grad, reference[name], rtol=1e-4, atol=1e-6 * reference[name].abs().max()), name
    assert torch.allclose(manual["loss_qvalue"], out["loss_qvalue"].detach(), rtol=1e-5)
    assert torch.allclose(batch["td_error"], td_autograd, rtol=1e-5) and td_autograd.shape == (16,)


def test_unit_importance_weights_are_uniform_replay():
    torch.manual_seed(0)
    loss, _, _ = _loss(version="v2")
    batch = _batch()
    torch.manual_seed(1)
    plain = loss.write_gradients(batch)["loss_qvalue"]
    torch.manual_seed(1)
    weighted = loss.write_gradients(batch.clone().set("priority_weight", torch.ones(16)))["loss_qvalue"]
    assert torch.allclose(plain, weighted)
