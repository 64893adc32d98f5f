"""bf16 precision: fp32 master weights and optimizer state, outputs near fp32, fp32 untouched."""

import copy
import math

import pytest
import torch

from regq_agent import precision
from regq_agent.networks import Actor, Critic
from regq_agent.racing.features import FeatureNet
from regq_agent.racing.greedy import train
from regq_agent.racing.presets import PRESETS
from tests.conftest import TINY

F = 64


def _batch(b=32, seed=0):
    g = torch.Generator().manual_seed(seed)
    return (torch.rand(b, F, generator=g), torch.rand(b, F, generator=g),
            torch.rand(b, 1, generator=g) * 2 - 1, torch.rand(b, 1, generator=g) * 2 - 1,
            torch.randn(b, generator=g) * 5 + 10)


def test_resolve_names_and_auto(monkeypatch):
    assert precision.resolve("fp32") == "fp32" and precision.resolve("bf16") == "bf16"
    monkeypatch.setattr(precision, "cpu_has_bf16", lambda: True)
    assert precision.resolve("auto") == "bf16"
    monkeypatch.setattr(precision, "cpu_has_bf16", lambda: False)
    assert precision.resolve("auto") == "fp32"
    with pytest.raises(ValueError, match="precision must be one of fp32, bf16, auto"):
        precision.resolve("fp16")


def test_config_refuses_an_unknown_precision():
    with pytest.raises(ValueError, match="precision must be one of"):
        PRESETS["smoke"].replace(precision="half")


def test_fp32_leaves_the_forward_pass_bit_identical():
    torch.manual_seed(0)
    critic = Critic(F, 1, (128, 128))
    same = precision.set_precision(copy.deepcopy(critic), "fp32")
    feat, prev, a, pa, _ = _batch()
    assert torch.equal(critic(feat, prev, a, pa), same(feat, prev, a, pa))


def test_bf16_critic_step_agrees_with_fp32_and_keeps_fp32_state():
    """One Adam step on the same batch: the TD loss within 1% and the gradient's direction
    within cosine 0.99 of fp32's; weights, gradients and Adam's moments stay float32."""
    torch.manual_seed(0)
    nets = {"fp32": Critic(F, 1, (256, 256))}
    nets["bf16"] = precision.set_precision(copy.deepcopy(nets["fp32"]), "bf16")
    feat, prev, a, pa, y = _batch(64)
    loss, grad, opts = {}, {}, {}
    for name, net in nets.items():
        opts[name] = torch.optim.Adam(net.parameters(), lr=1e-4)
        q = net(feat, prev, a, pa)
        assert q.dtype == torch.float32
        loss[name] = ((q - y) ** 2).mean()
        opts[name].zero_grad()
        loss[name].backward()
        grad[name] = torch.cat([p.grad.flatten() for p in net.parameters()])
        opts[name].step()
    assert math.isclose(loss["bf16"].item(), loss["fp32"].item(), rel_tol=1e-2)
    cos = torch.nn.functional.cosine_similarity(grad["bf16"], grad["fp32"], dim=0).item()
    assert cos > 0.99
    for p in nets["bf16"].parameters():
        assert p.dtype == torch.float32 and p.grad.dtype == torch.float32
        state = opts["bf16"].state[p]
        assert state["exp_avg"].dtype == torch.float32
        assert state["exp_avg_sq"].dtype == torch.float32


def test_bf16_shared_state_term_stays_close_to_fp32():
    torch.manual_seed(0)
    critic = Critic(F, 1, (256, 256))
    critic16 = precision.set_precision(copy.deepcopy(critic), "bf16")
    feat, prev, a, pa, _ = _batch(64)
    actions = torch.stack([a, torch.full_like(a, -1.0), torch.full_like(a, 1.0)])
    q = torch.stack([critic(feat, prev, x, pa) for x in actions])
    q16 = critic16.q_from_state(critic16.encode_state(feat, prev, pa), actions)
    assert q16.dtype == torch.float32
    assert (q16 - q).abs().max().item() < 2e-2 * max(1.0, q.abs().max().item())


def test_bf16_actor_and_features_stay_close_to_fp32():
    torch.manual_seed(0)
    actor = Actor(F, 1, (256, 256))
    actor16 = precision.set_precision(copy.deepcopy(actor), "bf16")
    feat, prev, *_ = _batch(64)
    assert (actor16(feat, prev) - actor(feat, prev)).abs().max().item() < 2e-2
    net = FeatureNet(1, input_size=48, feature_dim=32).freeze()
    net16 = precision.set_precision(copy.deepcopy(net), "bf16")
    frames = torch.randint(0, 256, (4, 48, 48, 3), dtype=torch.uint8).numpy()
    f32, f16 = net.features(frames), net16.features(frames)
    assert f16.dtype == torch.float32
    cos = torch.nn.functional.cosine_similarity(f16.flatten(), f32.flatten(), dim=0).item()
    assert cos > 0.99


@pytest.mark.slow
def test_a_tiny_bf16_run_trains_and_records_its_precision(tmp_path):
    summary = train(TINY.replace(precision="bf16"), tmp_path / "run")
    assert summary["epochs_tested"] == TINY.epochs + 1
    ck = torch.load(tmp_path / "run" / "checkpoint.pt", weights_only=False)
    assert ck["config"]["precision"] == "bf16"
    assert all(v.dtype == torch.float32 for v in ck["actor"].values())


def test_cpu_id_tells_apart_two_cpus_of_one_model_name():
    block = ("processor\t: {n}\nvendor_id\t: AuthenticAMD\ncpu family\t: {f}\nmodel\t\t: {m}\n"
             "model name\t: AMD EPYC\nstepping\t: 1\nflags\t\t: fpu avx2\n\n")
    zen4 = block.format(n=0, f=25, m=17) + block.format(n=1, f=25, m=99)
    zen2 = block.format(n=0, f=23, m=49)
    assert precision.cpu_id_of(zen4) == "AuthenticAMD family 25 model 17 stepping 1"
    assert precision.cpu_id_of(zen2) == "AuthenticAMD family 23 model 49 stepping 1"
    assert precision.cpu_id_of("processor\t: 0\ncpu family\t: 6\n") == "? family 6"
    assert precision.cpu_id_of("Hardware\t: BCM2835\n") is None
    assert precision.cpu_id()  # this machine's, never empty
