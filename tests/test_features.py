"""GoogLeNet / FeatureNet: torchvision key compatibility, shapes, freezing, weight loading."""

import numpy as np
import pytest
import torch

from regq_agent.racing.features import FeatureNet, GoogLeNet, WeightsError, preprocess_images

torch.set_num_threads(1)

# ---------------------------------------------------------------------------------------------
# Expected torchvision `googlenet` state-dict layout, written from torchvision's
# models/googlenet.py (not from regq code): BasicConv2d = conv (no bias) + bn; Inception =
# branch1 (1x1), branch2 = [1x1 reduce, 3x3], branch3 = [1x1 reduce, 3x3 (sic)],
# branch4 = [maxpool, 1x1 proj]; InceptionAux = conv 1x1->128, fc1 2048->1024, fc2 ->classes.
# ---------------------------------------------------------------------------------------------
TV_STEM = [  # name, in, out, kernel
    ("conv1", 3, 64, 7),
    ("conv2", 64, 64, 1),
    ("conv3", 64, 192, 3),
]
TV_INCEPTION = {  # name: in, 1x1, 3x3red, 3x3, 5x5red, 5x5, pool_proj
    "inception3a": (192, 64, 96, 128, 16, 32, 32),
    "inception3b": (256, 128, 128, 192, 32, 96, 64),
    "inception4a": (480, 192, 96, 208, 16, 48, 64),
    "inception4b": (512, 160, 112, 224, 24, 64, 64),
    "inception4c": (512, 128, 128, 256, 24, 64, 64),
    "inception4d": (512, 112, 144, 288, 32, 64, 64),
    "inception4e": (528, 256, 160, 320, 32, 128, 128),
    "inception5a": (832, 256, 160, 320, 32, 128, 128),
    "inception5b": (832, 384, 192, 384, 48, 128, 128),
}


def _tv_conv(prefix, cin, cout, k):
    return {
        f"{prefix}.conv.weight": (cout, cin, k, k),
        f"{prefix}.bn.weight": (cout,),
        f"{prefix}.bn.bias": (cout,),
        f"{prefix}.bn.running_mean": (cout,),
        f"{prefix}.bn.running_var": (cout,),
        f"{prefix}.bn.num_batches_tracked": (),
    }


def torchvision_googlenet_layout(num_classes=1000, aux_logits=False):
    keys = {}
    for name, cin, cout, k in TV_STEM:
        keys.update(_tv_conv(name, cin, cout, k))
    for name, (cin, c1, c3r, c3, c5r, c5, pp) in TV_INCEPTION.items():
        keys.update(_tv_conv(f"{name}.branch1", cin, c1, 1))
        keys.update(_tv_conv(f"{name}.branch2.0", cin, c3r, 1))
        keys.update(_tv_conv(f"{name}.branch2.1", c3r, c3, 3))
        keys.update(_tv_conv(f"{name}.branch3.0", cin, c5r, 1))
        keys.update(_tv_conv(f"{name}.branch3.1", c5r, c5, 3))
        keys.update(_tv_conv(f"{name}.branch4.1", cin, pp, 1))
    if aux_logits:
        for name, cin in (("aux1", 512), ("aux2", 528)):
            keys.update(_tv_conv(f"{name}.conv", cin, 128, 1))
            keys[f"{name}.fc1.weight"] = (1024, 2048)
            keys[f"{name}.fc1.bias"] = (1024,)
            keys[f"{name}.fc2.weight"] = (num_classes, 1024)
            keys[f"{name}.fc2.bias"] = (num_classes,)
    keys["fc.weight"] = (num_classes, 1024)
    keys["fc.bias"] = (num_classes,)
    return keys


def test_layout_spot_checks():
    layout = torchvision_googlenet_layout()
    assert layout["conv1.conv.weight"] == (64, 3, 7, 7)
    assert layout["inception3a.branch3.1.conv.weight"] == (32, 16, 3, 3)  # torchvision's 3x3
    assert layout["inception5b.branch4.1.bn.running_var"] == (128,)
    assert layout["fc.weight"] == (1000, 1024)
    # torchvision's published parameter count for googlenet (IMAGENET1K_V1 meta, no aux heads)
    n_params = sum(
        int(np.prod(s)) for k, s in layout.items() if "running" not in k and "num_batches" not in k
    )
    assert n_params == 6_624_904


@pytest.mark.parametrize("aux", [False, True])
def test_googlenet_state_dict_matches_torchvision(aux):
    model = GoogLeNet(num_classes=1000, aux_logits=aux)
    got = {k: tuple(v.shape) for k, v in model.state_dict().items()}
    assert got == torchvision_googlenet_layout(1000, aux)
    # same order as torchvision too (registration order conv1 ... inception5b, aux1, aux2, fc)
    assert list(got) == list(torchvision_googlenet_layout(1000, aux))


def _fake_torchvision_file(path, aux=True, seed=0):
    g = torch.Generator().manual_seed(seed)
    sd = {}
    for k, shape in torchvision_googlenet_layout(1000, aux).items():
        if k.endswith("num_batches_tracked"):
            sd[k] = torch.tensor(7)
        elif k.endswith("running_var"):
            sd[k] = torch.rand(shape, generator=g) + 0.5
        else:
            sd[k] = torch.randn(shape, generator=g) * 0.01
    torch.save(sd, path)
    return sd


def test_torchvision_file_loads_strict_into_googlenet(tmp_path):
    sd = _fake_torchvision_file(tmp_path / "googlenet.pth", aux=False)
    model = GoogLeNet(num_classes=1000)
    model.load_state_dict(torch.load(tmp_path / "googlenet.pth", weights_only=True), strict=True)
    got = model.inception4c.branch2[1].conv.weight
    assert torch.equal(got, sd["inception4c.branch2.1.conv.weight"])


@pytest.mark.parametrize("aux", [False, True])
def test_feature_net_loads_torchvision_weights(tmp_path, aux):
    sd = _fake_torchvision_file(tmp_path / "w.pth", aux=aux)
    net = FeatureNet(action_dim=2, input_size=32)
    fresh_row0 = net.backbone.fc.weight[0].detach().clone()
    net.load_backbone_weights(tmp_path / "w.pth")
    assert torch.equal(net.backbone.conv1.conv.weight, sd["conv1.conv.weight"])
    assert torch.equal(net.backbone.conv1.bn.running_var, sd["conv1.bn.running_var"])
    # 1000 ImageNet rows land at 1..1000; row 0 (TF-slim "background") stays fresh
    assert torch.equal(net.backbone.fc.weight[1:], sd["fc.weight"])
    assert torch.equal(net.backbone.fc.bias[1:], sd["fc.bias"])
    assert torch.equal(net.backbone.fc.weight[0], fresh_row0)
    assert net.backbone.fc.weight.shape == (1001, 1024)


def test_feature_net_reloads_its_own_backbone(tmp_path):
    a = FeatureNet(action_dim=1, input_size=32)
    torch.save({"state_dict": a.backbone.state_dict()}, tmp_path / "own.pth")
    b = FeatureNet(action_dim=1, input_size=32)
    b.load_backbone_weights(tmp_path / "own.pth")
    assert torch.equal(a.backbone.fc.weight, b.backbone.fc.weight)


def test_load_backbone_weights_errors(tmp_path):
    net = FeatureNet(action_dim=1, input_size=32)
    with pytest.raises(WeightsError, match="not found"):
        net.load_backbone_weights(tmp_path / "nope.pth")
    # truncated file
    _fake_torchvision_file(tmp_path / "w.pth", aux=False)
    data = (tmp_path / "w.pth").read_bytes()
    (tmp_path / "cut.pth").write_bytes(data[: len(data) // 2])
    with pytest.raises(WeightsError, match=r"cut\.pth"):
        net.load_backbone_weights(tmp_path / "cut.pth")
    # garbage
    (tmp_path / "junk.pth").write_bytes(b"not a torch file at all")
    with pytest.raises(WeightsError, match="could not read"):
        net.load_backbone_weights(tmp_path / "junk.pth")
    # wrong architecture
    torch.save({"conv1.conv.weight": torch.zeros(1)}, tmp_path / "other.pth")
    with pytest.raises(WeightsError, match="missing keys"):
        net.load_backbone_weights(tmp_path / "other.pth")
    # not a state dict
    torch.save([1, 2, 3], tmp_path / "list.pth")
    with pytest.raises(WeightsError, match="state dict"):
        net.load_backbone_weights(tmp_path / "list.pth")


def test_shapes_and_head_range():
    net = FeatureNet(action_dim=2, input_size=32).eval()
    frames = np.random.default_rng(0).integers(0, 256, size=(3, 32, 32, 3), dtype=np.uint8)
    with torch.no_grad():
        out = net(frames)
    assert out.shape == (3, 2)
    assert (out.abs() < 1).all()
    feats = net.features(frames)
    assert feats.shape == (3, 1001) and feats.dtype == torch.float32
    # single frame (H, W, 3) is a batch of one
    assert net.features(frames[0]).shape == (1, 1001)


def test_features_batched_equals_unbatched():
    net = FeatureNet(action_dim=1, input_size=32).freeze()
    frames = torch.randint(0, 256, (5, 32, 32, 3), dtype=torch.uint8)
    whole = net.features(frames, batch_size=64)
    chunked = net.features(frames, batch_size=2)
    torch.testing.assert_close(whole, chunked, rtol=1e-4, atol=1e-5)


def test_freeze_stops_gradients_and_keeps_eval():
    net = FeatureNet(action_dim=1, input_size=32)
    frames = torch.randint(0, 256, (2, 32, 32, 3), dtype=torch.uint8)
    assert net.features(frames).requires_grad
    net.freeze()
    net.train()  # a frozen net stays in eval mode (BN statistics fixed)
    assert not net.training and not net.backbone.conv1.bn.training
    out = net.features(frames)
    assert not out.requires_grad
    assert all(not p.requires_grad for p in net.parameters())


def test_upsampling_input_size():
    net = FeatureNet(action_dim=1, input_size=(40, 48)).freeze()
    frames = torch.randint(0, 256, (2, 24, 24, 3), dtype=torch.uint8)
    x = preprocess_images(frames, net.input_size)
    assert x.shape == (2, 3, 40, 48)
    assert x.is_contiguous(memory_format=torch.channels_last)
    assert net.features(frames).shape == (2, 1001)


def test_preprocess_normalisation():
    frames = torch.tensor([0, 255, 51], dtype=torch.uint8).view(1, 1, 1, 3).expand(1, 16, 16, 3)
    x = preprocess_images(frames)
    # 0 -> -1 ; 255 -> 1 ; 51 -> 51/127.5 - 1 = -0.6
    assert x[0, :, 0, 0].tolist() == pytest.approx([-1.0, 1.0, -0.6])
    # float NCHW passes through unchanged
    f = torch.full((1, 3, 16, 16), 0.25)
    assert torch.equal(preprocess_images(f), f)


@pytest.mark.parametrize(
    "bad",
    [
        torch.zeros(2, 32, 32, 4, dtype=torch.uint8),  # 4 channels
        torch.zeros(2, 32, 32),  # float, wrong rank
        torch.zeros(1, 3, 8, 8),  # too small
    ],
)
def test_preprocess_rejects_bad_input(bad):
    with pytest.raises(ValueError):
        preprocess_images(bad)


def test_bad_constructor_arguments():
    with pytest.raises(ValueError, match="action_dim"):
        FeatureNet(action_dim=0)
    with pytest.raises(ValueError, match="input_size"):
        FeatureNet(action_dim=1, input_size=8)
    with pytest.raises(ValueError, match="feature_activation"):
        FeatureNet(action_dim=1, feature_activation="gelu")


def test_fine_tune_step_reduces_supervised_loss():
    from regq_agent.losses import supervised_loss

    torch.manual_seed(0)
    net = FeatureNet(action_dim=1, input_size=32)
    frames = torch.randint(0, 256, (8, 32, 32, 3), dtype=torch.uint8)
    target = torch.full((8, 1), 0.5)
    opt = torch.optim.Adam(net.parameters(), lr=1e-4)
    losses = []
    for _ in range(5):
        loss = supervised_loss(net(frames), target)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert losses[-1] < losses[0]


def test_fresh_frozen_net_keeps_unit_scale_activations():
    # Tiny activations in eval mode become float32 denormals, which are ~10x slower on CPU.
    torch.manual_seed(0)
    net = FeatureNet(action_dim=1, input_size=64).freeze()
    frames = torch.randint(0, 256, (4, 64, 64, 3), dtype=torch.uint8)
    with torch.no_grad():
        pooled = net.backbone.pooled(preprocess_images(frames))
    assert pooled.abs().mean() > 1e-2
