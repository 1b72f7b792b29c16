"""The fused SAC loss (agent.loss=fused, and CrossQ on it, agent.loss=crossq): the same objectives as Eq. 3.2-3.9 on the same networks."""

import pytest
import torch
from omegaconf import OmegaConf
from torchrl.data import Bounded
from torchrl.modules import TanhNormal

from safefall.learning.agent import make_loss_module, make_optimizer, make_sac_agent
from safefall.config import AgentConfig
from safefall.learning.train import make_update

OBS, ACT = 97, 8


def _fused(**kw):
    cfg = OmegaConf.structured(AgentConfig(**{"hidden_units": 32, "batch_size": 16, "loss": "fused", **kw}))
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
    action, log_prob, _ = loss.sample(obs)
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


@pytest.mark.parametrize("version,critics", [("v1", {"q1", "q2", "value"}), ("v2", {"q1", "q2"})])
def test_the_sequential_orders_halves_train_the_critics_then_the_actor_and_alpha(version, critics):
    """agent.update_order=sequential: the first half's backward reaches only the critics, the
    second's only the actor and log alpha, so each Adam step moves only its own networks."""
    _, loss, _, _ = _fused(version=version)
    for half, owners in ((loss.critic_losses, critics), (loss.policy_losses, {"actor_net", "log_alpha"})):
        loss.zero_grad(set_to_none=True)
        out = half(_batch())
        sum(out[k] for k in ("loss_qvalue", "loss_value", "loss_actor", "loss_alpha") if k in out.keys()).backward()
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


@pytest.mark.parametrize("version", ["v1", "v2"])
def test_fused_and_torchrl_losses_agree_on_one_batch(version):
    """On the same actor, Q-nets (and V, in v1) the two losses compute the same objectives (v1:
    Eq. 3.2-3.9; v2: Haarnoja 2018b). They differ only in how they spend samples (TorchRL's v1: each
    Q-net on its own half of the batch, a second policy sample for the actor loss), so on a large
    batch every loss agrees to 2 %."""
    from tensordict import TensorDict
    n = 8192
    torch.manual_seed(0)
    cfg = OmegaConf.structured(AgentConfig(hidden_units=32, batch_size=n, version=version))
    actor, q, v = make_sac_agent(Bounded(-1, 1, shape=(ACT,)), torch.rand(OBS) + 0.5, cfg)
    reference, _ = make_loss_module(actor, q, v, cfg, ACT, 0.0)
    fused, _ = make_loss_module(actor, q, v, OmegaConf.merge(cfg, {"loss": "fused"}), ACT, 0.0)
    stacked = reference.qvalue_network_params  # TorchRL's two Q-nets, stacked: give the fused loss the same two
    with torch.no_grad():
        for i, net in enumerate((fused.q1, fused.q2)):
            for name, param in net.named_parameters():
                param.copy_(stacked[i][("module", *name.split("."))])
        if version == "v2":  # and the same targets (at the start, copies of the Q-nets)
            fused.q1_target.load_state_dict(fused.q1.state_dict())
            fused.q2_target.load_state_dict(fused.q2.state_dict())
    batch = TensorDict({"observation": torch.randn(n, OBS), "action": torch.rand(n, ACT) * 2 - 1,
                        ("next", "observation"): torch.randn(n, OBS), ("next", "reward"): torch.randn(n, 1),
                        ("next", "done"): torch.zeros(n, 1, dtype=torch.bool),
                        ("next", "terminated"): torch.zeros(n, 1, dtype=torch.bool)}, [n])
    with torch.no_grad():
        torch.manual_seed(1)
        a = reference(batch.clone())
        torch.manual_seed(1)
        b = fused(batch.clone())
    keys = ("loss_actor", "loss_qvalue", "loss_alpha") + (("loss_value",) if version == "v1" else ())
    for key in keys:
        assert float(b[key]) == pytest.approx(float(a[key]), rel=0.02), key


def test_v2_bootstraps_on_the_target_q_nets_and_not_past_termination():
    _, loss, target, _ = _fused(version="v2")
    assert loss.value is None and not hasattr(loss, "value_target")
    batch = _batch(terminated=True)
    with torch.no_grad():
        loss.q1_target.mlp[-1].bias.add_(1000.0)  # a huge target would dominate a bootstrapped target
        q1 = loss.q1(batch["observation"], batch["action"]).squeeze(-1)
        q2 = loss.q2(batch["observation"], batch["action"]).squeeze(-1)
        r = batch["next", "reward"].squeeze(-1)
        expected = ((q1 - r) ** 2).mean() + ((q2 - r) ** 2).mean()  # TorchRL's v2 scale: the sum
        assert torch.allclose(loss(batch)["loss_qvalue"], expected, rtol=1e-5)
    before = [t.clone() for t in loss.q1_target.parameters()]
    with torch.no_grad():
        for p in loss.q1.parameters():
            p.add_(1.0)
    target.step()
    for t, b, p in zip(loss.q1_target.parameters(), before, loss.q1.parameters()):
        assert torch.allclose(t, b + 0.01 * (p - b))


@pytest.mark.parametrize("kind", ["torchrl", "fused"])
def test_the_actor_and_the_critics_learn_at_their_own_rates(kind):
    cfg = OmegaConf.structured(AgentConfig(hidden_units=16, loss=kind, lr=3e-4, critic_lr=1e-3, version="v2"))
    actor, q, v = make_sac_agent(Bounded(-1, 1, shape=(ACT,)), torch.ones(OBS), cfg)
    loss, _ = make_loss_module(actor, q, v, cfg, ACT, 0.0)
    opt = make_optimizer(loss, cfg)
    lrs = [g["lr"] for g in opt.param_groups]
    sizes = [sum(p.numel() for p in g["params"]) for g in opt.param_groups]
    actor_size = sum(p.numel() for p in actor.parameters())
    assert lrs == [3e-4, 1e-3, 3e-4] and sizes[0] == actor_size and sizes[2] == 1
    assert sizes[1] == sum(p.numel() for n, p in loss.named_parameters() if n != "log_alpha") - actor_size


def test_caps_smoothness_is_zero_for_a_constant_policy_input_and_trains_only_the_actor():
    """CAPS (agent.caps_temporal): ||mu(s) - mu(s')|| vanishes when s' = s and otherwise reaches
    the actor alone."""
    _, loss, _, _ = _fused(caps_temporal=1.0)
    same = _batch()
    same["next", "observation"] = same["observation"].clone()
    assert float(loss(same)["loss_smoothness"]) == 0.0
    out = loss(_batch())
    assert float(out["loss_smoothness"]) > 0.0
    loss.zero_grad()
    loss.smoothness(_batch()["observation"], _batch()["next", "observation"],
                    loss.mean_action(_batch()["observation"])).backward()
    touched = {name.split(".")[0] for name, p in loss.named_parameters() if p.grad is not None and p.grad.abs().sum() > 0}
    assert touched == {"actor_net"}


def test_caps_spatial_noise_scales_with_each_inputs_range():
    cfg = OmegaConf.structured(AgentConfig(hidden_units=32, batch_size=16, loss="fused", caps_spatial=1.0, caps_sigma=0.02))
    scale = torch.rand(OBS) * 100 + 0.01
    actor, q, v = make_sac_agent(Bounded(-1, 1, shape=(ACT,)), scale, cfg)
    loss, _ = make_loss_module(actor, q, v, cfg, ACT, 0.0, input_scale=scale)
    assert torch.allclose(loss._caps_noise, 0.02 * scale)


def test_caps_with_torchrls_loss_is_rejected(make_cfg):
    from safefall.config import ConfigError, validate
    with pytest.raises(ConfigError, match="agent.loss=fused"):
        validate(make_cfg("agent.caps_temporal=0.1"))


@pytest.mark.parametrize("kind", ["torchrl", "fused"])
@pytest.mark.parametrize("version", ["v1", "v2"])
def test_an_n_step_transition_discounts_its_bootstrap_by_gamma_to_the_n(kind, version):
    """agent.n_step: a stored ``steps_to_next_obs`` of 3 at gamma 0.9 gives the critics the target
    that gamma 0.9^3 gives a one-step transition, in both loss paths (TorchRL's TD0 estimator reads
    the key; the fused loss raises gamma to it)."""
    torch.manual_seed(0)
    n = 64
    cfg = OmegaConf.structured(AgentConfig(hidden_units=16, batch_size=n, loss=kind, version=version, gamma=0.9))
    actor, q, v = make_sac_agent(Bounded(-1, 1, shape=(ACT,)), torch.rand(OBS) + 0.5, cfg)
    loss, _ = make_loss_module(actor, q, v, cfg, ACT, 0.0)
    batch = _batch(n)
    batch.set(("next", "done"), torch.zeros(n, 1, dtype=torch.bool))

    def q_loss(td, gamma):
        if kind == "fused":
            loss.gamma = gamma
        else:
            loss.make_value_estimator(gamma=gamma)
        torch.manual_seed(1)
        with torch.no_grad():
            return float(loss(td)["loss_qvalue"])

    three_steps = q_loss(batch.clone().set("steps_to_next_obs", torch.full((n, 1), 3.0)), 0.9)
    assert three_steps == pytest.approx(q_loss(batch.clone(), 0.9 ** 3), rel=1e-5)
    assert three_steps != pytest.approx(q_loss(batch.clone(), 0.9), rel=1e-3)  # the key changed the target


def _crossq(**kw):
    return _fused(loss="crossq", version="v2", **kw)


def test_crossq_has_no_target_networks():
    """CrossQ (agent.loss=crossq) bootstraps on the critics themselves: nothing to Polyak-average."""
    _, loss, target, _ = _crossq()
    assert {name for name, _ in loss.named_children()} == {"actor_net", "q1", "q2"} and target.pairs == []


def test_crossq_critics_see_both_halves_in_one_training_pass_and_the_actor_reads_running_statistics():
    """Bhatt et al.: (s, a) and (s', a') go through each critic together, in training mode, so the
    normalisation statistics cover both; the actor's loss reads the critics in eval mode."""
    _, loss, _, _ = _crossq()
    calls = []
    loss.q1.register_forward_hook(lambda module, args, out: calls.append((args[0].shape[0], module.training)))
    loss(_batch(16))
    assert calls == [(32, True), (16, False)]
    assert loss.q1.training


def test_crossq_regresses_the_batch_half_of_the_joint_pass_on_the_target():
    """Each critic's Q(s, a) is read from the joint pass over (s, a) and (s', a'), normalised by
    the statistics of both; at a terminated transition the target is the reward alone."""
    _, loss, _, _ = _crossq()
    batch = _batch(16, terminated=True)  # no bootstrap: the target is the reward alone
    torch.manual_seed(0)
    q = loss(batch)["loss_qvalue"]
    both = torch.cat([batch["observation"], batch["next", "observation"]])
    torch.manual_seed(0)
    next_action, _, _ = loss.sample(batch["next", "observation"])
    both_action = torch.cat([batch["action"], next_action])
    reward = batch["next", "reward"].squeeze(-1)
    expected = sum(((net(both, both_action).squeeze(-1)[:16] - reward) ** 2).mean() for net in (loss.q1, loss.q2))
    assert torch.allclose(q, expected, rtol=1e-4)


def test_batch_renorm_uses_batch_statistics_until_warmup_then_corrects_toward_running_ones():
    from safefall.learning.agent import BatchRenorm
    norm = BatchRenorm(3, warmup_steps=2, momentum=0.5)
    x = torch.randn(64, 3) * 4 + 2
    batch_normed = (x - x.mean(0)) / (x.var(0, unbiased=False) + norm.eps).sqrt()
    for _ in range(2):  # warm-up: plain batch normalisation
        assert torch.allclose(norm(x), batch_normed, atol=1e-5)
    assert torch.allclose(norm.running_mean, 0.75 * x.mean(0), atol=1e-5)  # two steps halfway to the batch mean
    assert not torch.allclose(norm(x), batch_normed, atol=1e-3)  # after warm-up: r and d toward the running stats
    norm.eval()
    expected = (x - norm.running_mean) / (norm.running_var + norm.eps).sqrt()
    assert torch.allclose(norm(x), expected, atol=1e-5)
    assert int(norm.num_batches_tracked) == 3


def test_crossq_needs_sac_v2(make_cfg):
    from safefall.config import ConfigError, validate
    with pytest.raises(ConfigError, match=r"agent\.loss=crossq.*agent\.version=v1"):
        validate(make_cfg("agent.loss=crossq", "agent.version=v1"))
    validate(make_cfg("agent.loss=crossq", "agent.version=v2"))
