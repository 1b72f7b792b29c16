"""The SAC agent: Eq. 4.2 initialisation, the entropy mapping, Table 1 defaults."""

import math

import pytest
import torch
from omegaconf import OmegaConf
from torch import nn
from torchrl.data import Bounded

from safefall.learning.agent import (ActorWarmup, LearningRateDecay, PolicyAverage, input_scaled_init_, make_loss_module,
                                    make_sac_agent, target_entropy)
from safefall.config import AgentConfig


def test_input_scaled_init_bounds_each_column_by_its_input_scale():
    torch.manual_seed(0)
    layer = nn.Linear(4, 2000)
    scale = torch.tensor([0.01, 1.0, 10.0, 1000.0])
    input_scaled_init_(layer, scale)
    bound = 1 / (math.sqrt(4) * scale)
    w = layer.weight.detach()
    assert (w.abs() <= bound).all()
    # uniform on [-b, b]: the largest draw of 2000 is close to b, the mean |w| is b/2
    torch.testing.assert_close(w.abs().amax(0), bound, rtol=0.01, atol=0)
    torch.testing.assert_close(w.abs().mean(0), bound / 2, rtol=0.05, atol=0)


def test_scaled_inputs_contribute_equally_to_the_first_layer():
    torch.manual_seed(0)
    layer = nn.Linear(3, 512)
    scale = torch.tensor([0.1, 10.0, 500.0])
    input_scaled_init_(layer, scale)
    contribution = (layer.weight.detach() * scale).abs().mean(0)  # each input at its max
    assert contribution.max() / contribution.min() < 1.15


def test_input_scale_must_match_and_be_positive():
    with pytest.raises(ValueError, match="3 entries, the layer 4 inputs"):
        input_scaled_init_(nn.Linear(4, 2), torch.ones(3))
    with pytest.raises(ValueError, match="positive"):
        input_scaled_init_(nn.Linear(2, 2), torch.tensor([1.0, 0.0]))


def test_every_network_gets_the_scaled_first_layer():
    cfg = OmegaConf.structured(AgentConfig(hidden_units=32))
    scale = torch.linspace(1, 100, 5)
    actor, qvalue, value = make_sac_agent(Bounded(-1, 1, shape=(2,)), scale, cfg)
    for net, n_in, s in ((actor, 5, scale), (value, 5, scale), (qvalue, 7, torch.cat([scale, torch.ones(2)]))):
        first = next(m for m in net.modules() if isinstance(m, nn.Linear))
        assert first.in_features == n_in
        assert (first.weight.detach().abs() <= 1 / (math.sqrt(n_in) * s) + 1e-7).all()


def test_normalised_inputs_are_divided_by_their_scale_before_the_first_layer():
    """agent.normalise_inputs: every network sees obs / max|obs|, and Eq. 4.2 draws its first layer
    as for inputs of scale 1 (bound 1 / sqrt(n)), the same function at initialisation as Eq. 4.2."""
    cfg = OmegaConf.structured(AgentConfig(hidden_units=32, normalise_inputs=True))
    scale = torch.tensor([0.5, 10.0, 1000.0])
    actor, qvalue, value = make_sac_agent(Bounded(-1, 1, shape=(2,)), scale, cfg)
    obs = torch.randn(5, 3) * scale
    for net, inputs in ((value.module, obs), (qvalue.module.mlp, torch.cat([obs, torch.rand(5, 2)], -1))):
        norm, mlp = net
        first = next(m for m in mlp.modules() if isinstance(m, nn.Linear))
        assert (first.weight.detach().abs() <= 1 / math.sqrt(first.in_features) + 1e-7).all()
        torch.testing.assert_close(net(inputs), mlp(inputs / torch.cat([scale, torch.ones(inputs.shape[-1] - 3)])))
    assert "0.inv_scale" in value.module.state_dict()  # the scale travels with a saved network


def test_without_normalisation_the_networks_keep_the_thesis_layout():
    cfg = OmegaConf.structured(AgentConfig(hidden_units=32))
    _, _, value = make_sac_agent(Bounded(-1, 1, shape=(2,)), torch.ones(3), cfg)
    assert not any(k.endswith("inv_scale") for k in value.state_dict())


def test_networks_follow_table_1():
    cfg = OmegaConf.structured(AgentConfig())
    actor, qvalue, value = make_sac_agent(Bounded(-1, 1, shape=(8,)), torch.ones(97), cfg)
    layers = [m for m in value.modules() if isinstance(m, nn.Linear)]
    assert [(l.in_features, l.out_features) for l in layers] == [(97, 512), (512, 512), (512, 1)]
    assert any(isinstance(m, nn.ReLU) for m in value.modules())
    assert (cfg.lr, cfg.alpha_lr, cfg.batch_size, cfg.buffer_size, cfg.gamma, cfg.tau) == (1e-4, 3e-4, 128, 20000, 0.99, 0.01)


@pytest.mark.parametrize("h_min,expected", [(0.0, 0.0), (-0.5, -4.0)])
def test_per_actuator_entropy_maps_to_torchrl_summed_target(h_min, expected):
    assert target_entropy(h_min, 8) == expected
    cfg = OmegaConf.structured(AgentConfig(hidden_units=16))
    actor, qvalue, value = make_sac_agent(Bounded(-1, 1, shape=(8,)), torch.ones(4), cfg)
    loss, _ = make_loss_module(actor, qvalue, value, cfg, 8, h_min)
    assert float(loss.target_entropy) == expected
    # the thesis's alpha weighs the mean log-prob over actuators, TorchRL's the sum: alpha / M
    assert loss.log_alpha.exp().item() == pytest.approx(1.0 / 8)


@pytest.mark.parametrize("loss_kind", ["torchrl", "fused"])
@pytest.mark.parametrize("scale,expected", [("per_actuator", 2.0 / 8), ("summed", 2.0)])
def test_alpha_init_is_read_on_the_scale_agent_alpha_scale_names(loss_kind, scale, expected):
    """per_actuator (the thesis): alpha_init weighs the mean log-probability, so TorchRL's alpha is
    alpha_init / M; summed (env=gym, the textbook): alpha_init is TorchRL's alpha itself."""
    cfg = OmegaConf.structured(AgentConfig(hidden_units=16, alpha_init=2.0, alpha_scale=scale, loss=loss_kind))
    actor, qvalue, value = make_sac_agent(Bounded(-1, 1, shape=(8,)), torch.ones(4), cfg)
    loss, _ = make_loss_module(actor, qvalue, value, cfg, 8, 0.0)
    assert loss.log_alpha.exp().item() == pytest.approx(expected)


def test_value_form_of_sac_with_a_polyak_value_target():
    cfg = OmegaConf.structured(AgentConfig(hidden_units=16))
    actor, qvalue, value = make_sac_agent(Bounded(-1, 1, shape=(8,)), torch.ones(4), cfg)
    loss, update = make_loss_module(actor, qvalue, value, cfg, 8, 0.0)
    assert loss._version == 1 and loss.delay_value and not loss.delay_qvalue and not loss.delay_actor
    assert update.eps == pytest.approx(1 - 0.01)


def _small_actor():
    cfg = OmegaConf.structured(AgentConfig(hidden_units=16))
    return make_sac_agent(Bounded(-1, 1, shape=(2,)), torch.ones(3), cfg)[0]


def test_without_averaging_the_shipped_policy_is_the_actor_itself():
    actor = _small_actor()
    average = PolicyAverage(actor, 0.0)
    assert average.module is actor and average.state_dict() is None


def test_the_policy_average_moves_tau_of_the_way_to_the_actor_at_each_update():
    actor = _small_actor()
    average = PolicyAverage(actor, 0.25)
    start = [p.detach().clone() for p in average.module.parameters()]
    with torch.no_grad():
        for p in actor.parameters():
            p.add_(1.0)
    average.update()
    for s, a, p in zip(start, average.module.parameters(), actor.parameters()):
        assert torch.allclose(a, s + 0.25 * (p - s))
    assert not any(a.requires_grad for a in average.module.parameters())


def test_a_policy_average_rate_outside_0_1_is_refused():
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        PolicyAverage(_small_actor(), 1.5)


@pytest.mark.parametrize("loss_kind", ["torchrl", "fused"])
def test_critic_layer_norm_normalises_every_hidden_layer_of_the_critics_only(loss_kind):
    from omegaconf import OmegaConf
    from torch import nn
    from torchrl.data import Bounded

    from safefall.config import AgentConfig
    from safefall.learning.agent import make_loss_module, make_sac_agent
    cfg = OmegaConf.structured(AgentConfig(hidden_units=16, critic_layer_norm=True, loss=loss_kind))
    actor, q, v = make_sac_agent(Bounded(-1, 1, shape=(8,)), torch.ones(97), cfg)
    assert sum(isinstance(m, nn.LayerNorm) for m in q.modules()) == 2
    assert sum(isinstance(m, nn.LayerNorm) for m in v.modules()) == 2
    assert not any(isinstance(m, nn.LayerNorm) for m in actor.modules())
    loss, _ = make_loss_module(actor, q, v, cfg, 8, 0.0)
    from tensordict import TensorDict
    n = 8
    batch = TensorDict({"observation": torch.randn(n, 97), "action": torch.rand(n, 8) * 2 - 1,
                        ("next", "observation"): torch.randn(n, 97), ("next", "reward"): torch.randn(n, 1),
                        ("next", "done"): torch.zeros(n, 1, dtype=torch.bool),
                        ("next", "terminated"): torch.zeros(n, 1, dtype=torch.bool)}, [n])
    assert torch.isfinite(loss(batch)["loss_qvalue"])


def test_the_warmup_holds_the_actor_and_alpha_and_leaves_a_decayed_rate_in_force_after_it():
    params = [torch.nn.Parameter(torch.zeros(1)) for _ in range(3)]
    optimizer = torch.optim.Adam([{"params": [params[0]], "lr": 1e-3}, {"params": [params[1]], "lr": 2e-3},
                                  {"params": [params[2]], "lr": 3e-4}])
    decay, warmup = LearningRateDecay(optimizer, 1000, 0.1), ActorWarmup(optimizer, 100)
    rates = []
    for frames in (50, 500):
        decay.apply(frames)
        warmup.apply(frames)
        rates.append([g["lr"] for g in optimizer.param_groups])
    assert rates[0] == [0.0, pytest.approx(2e-3 * 0.955), 0.0]  # the critics learn, decayed
    assert rates[1] == [pytest.approx(1e-3 * 0.55), pytest.approx(2e-3 * 0.55), 3e-4]  # the decay's rate, alpha's own
