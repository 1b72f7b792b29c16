"""The fused SAC v1 loss (agent.loss=fused): the same objectives as Eq. 3.2-3.9 on the same networks."""

import pytest
import torch
from omegaconf import OmegaConf
from torchrl.data import Bounded
from torchrl.modules import TanhNormal

from safefall.agent import make_loss_module, make_optimizer, make_sac_agent
from safefall.config import AgentConfig
from safefall.train import make_update

OBS, ACT = 97, 8


def _fused(**kw):
    cfg = OmegaConf.structured(AgentConfig(hidden_units=32, batch_size=16, loss="fused", **kw))
    actor, q, v = make_sac_agent(Bounded(-1, 1, shape=(ACT,)), torch.rand(OBS) + 0.5, cfg)
    loss, target = make_loss_module(actor, q, v, cfg, ACT, 0.0)
    return actor, loss, target, cfg


def _batch(n=16, terminated=False):
    from tensordict import TensorDict
    return TensorDict({"observation": torch.randn(n, OBS), "action": torch.rand(n, ACT) * 2 - 1,
                       ("next", "observation"): torch.randn(n, OBS), ("next", "reward"): torch.randn(n, 1),
                       ("next", "terminated"): torch.full((n, 1), terminated)}, [n])


def test_the_log_probability_is_the_tanh_normal_one():
    _, loss, _, _ = _fused()
    obs = torch.randn(5, OBS)
    torch.manual_seed(3)
    action, log_prob = loss.sample(obs)
    loc, scale = loss.actor_net(obs)
    reference = TanhNormal(loc, scale, low=-1.0, high=1.0).log_prob(action)
    assert torch.allclose(log_prob, reference, atol=1e-3)


@pytest.mark.parametrize("key,owners", [("loss_qvalue", {"q1", "q2"}), ("loss_value", {"value"}),
                                        ("loss_actor", {"actor_net"}), ("loss_alpha", {"log_alpha"})])
def test_each_loss_trains_only_its_own_network(key, owners):
    _, loss, _, _ = _fused()
    loss(_batch())[key].backward()
    touched = {name.split(".")[0] for name, p in loss.named_parameters() if p.grad is not None and p.grad.abs().sum() > 0}
    assert touched == owners


def test_the_critics_share_the_policy_and_are_independent():
    actor, loss, _, _ = _fused()
    assert loss.actor_net is actor.module[0].module  # the collector's policy trains
    w1 = next(p for p in loss.q1.parameters())
    w2 = next(p for p in loss.q2.parameters())
    assert w1.shape == w2.shape and not torch.equal(w1, w2)


def test_a_terminated_transition_does_not_bootstrap():
    _, loss, _, _ = _fused()
    batch = _batch(terminated=True)
    with torch.no_grad():
        loss.value_target[-1].bias.add_(1000.0)  # a huge state value would dominate the target
        q1 = loss.q1(batch["observation"], batch["action"]).squeeze(-1)
        q2 = loss.q2(batch["observation"], batch["action"]).squeeze(-1)
        r = batch["next", "reward"].squeeze(-1)
        expected = 0.5 * (((q1 - r) ** 2).mean() + ((q2 - r) ** 2).mean())
        assert torch.allclose(loss(batch)["loss_qvalue"], expected, rtol=1e-5)


def test_the_value_target_follows_at_rate_tau():
    _, loss, target, cfg = _fused()
    v, t = next(loss.value.parameters()), next(loss.value_target.parameters())
    with torch.no_grad():
        v.add_(1.0)
    before = t.clone()
    target.step()
    assert torch.allclose(t, before + cfg.tau * (v - before))


def test_fused_updates_lower_the_critic_loss_on_a_fixed_batch():
    _, loss, target, cfg = _fused()
    update = make_update(loss, make_optimizer(loss, OmegaConf.merge(cfg, {"lr": 1e-3})), target)
    batch = _batch(64)
    first = update(batch)["loss_qvalue"]
    for _ in range(100):
        last = update(batch)["loss_qvalue"]
    assert last < 0.5 * first


def test_fused_and_torchrl_losses_agree_on_one_batch():
    """On the same actor, Q-nets and V, the two losses compute the same objectives (Eq. 3.2-3.9).
    They differ only in how they spend samples (TorchRL: each Q-net on its own half of the batch,
    a second policy sample for the actor loss), so on a large batch the four losses agree to 2 %."""
    from tensordict import TensorDict
    n = 8192
    torch.manual_seed(0)
    cfg = OmegaConf.structured(AgentConfig(hidden_units=32, batch_size=n))
    actor, q, v = make_sac_agent(Bounded(-1, 1, shape=(ACT,)), torch.rand(OBS) + 0.5, cfg)
    reference, _ = make_loss_module(actor, q, v, cfg, ACT, 0.0)
    fused, _ = make_loss_module(actor, q, v, OmegaConf.merge(cfg, {"loss": "fused"}), ACT, 0.0)
    stacked = reference.qvalue_network_params  # TorchRL's two Q-nets, stacked: give the fused loss the same two
    with torch.no_grad():
        for i, net in enumerate((fused.q1, fused.q2)):
            for name, param in net.named_parameters():
                param.copy_(stacked[i][("module", *name.split("."))])
    batch = TensorDict({"observation": torch.randn(n, OBS), "action": torch.rand(n, ACT) * 2 - 1,
                        ("next", "observation"): torch.randn(n, OBS), ("next", "reward"): torch.randn(n, 1),
                        ("next", "done"): torch.zeros(n, 1, dtype=torch.bool),
                        ("next", "terminated"): torch.zeros(n, 1, dtype=torch.bool)}, [n])
    with torch.no_grad():
        torch.manual_seed(1)
        a = reference(batch.clone())
        torch.manual_seed(1)
        b = fused(batch.clone())
    for key in ("loss_actor", "loss_qvalue", "loss_value", "loss_alpha"):
        assert float(b[key]) == pytest.approx(float(a[key]), rel=0.02), key
