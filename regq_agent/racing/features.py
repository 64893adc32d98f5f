"""InceptionV1 (GoogLeNet) features for the racing agent (paper Sec. III-B).

The paper fine-tunes TF-slim's InceptionV1 on single frames (image -> reference control) and
then uses the output of a new fully connected *feature layer*, placed after the 1001-wide
logits layer, as the state representation of the actor and critic. Only these 1001-d features
go into the replay buffer, never images.

:class:`GoogLeNet` is written here from the architecture of torchvision's ``googlenet``
(torchvision itself is not a dependency). Its parameter and buffer names and shapes are
torchvision's, so a state dict saved from ``torchvision.models.googlenet()`` loads with
``strict=True`` (``tests/test_features.py`` checks the key list). Like torchvision it keeps
the 3x3 (not 5x5) convolution in the "5x5" branch, the known quirk of the ported weights.

:class:`FeatureNet` = backbone -> 1001 logits -> 1001 feature layer -> control head (tanh).

Input normalisation: ``uint8`` RGB pixels are mapped to ``[-1, 1]`` by ``x / 127.5 - 1``.
This is TF-slim's Inception preprocessing, and it is also what torchvision's ImageNet weights
(ported from TensorFlow) see: with ``transform_input=True`` torchvision converts its
mean/std-normalised input back to exactly ``x / 127.5 - 1``. So a torchvision weights file is
used here with ``transform_input`` left out and the ``[-1, 1]`` scaling done once, up front.

>>> import torch
>>> net = FeatureNet(action_dim=1, input_size=64)
>>> frames = torch.zeros(2, 64, 64, 3, dtype=torch.uint8)
>>> net.features(frames).shape
torch.Size([2, 1001])
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from regq_agent.precision import compute

__all__ = [
    "NUM_LOGITS",
    "FeatureNet",
    "GoogLeNet",
    "WeightsError",
    "preprocess_images",
]

#: Width of TF-slim InceptionV1's logits layer: 1000 ImageNet classes + 1 background class.
NUM_LOGITS = 1001

#: Smallest input side GoogLeNet accepts (torchvision's ``min_size``).
MIN_INPUT_SIZE = 15


class WeightsError(RuntimeError):
    """A backbone weights file is missing, unreadable or not in torchvision's format."""


class BasicConv2d(nn.Module):
    """Conv (no bias) -> BatchNorm (eps 1e-3) -> ReLU; keys ``conv.weight``, ``bn.*``."""

    def __init__(
        self,
        in_channels: int,
        out_channels: int,
        kernel_size: int,
        stride: int = 1,
        padding: int = 0,
    ) -> None:
        super().__init__()
        self.conv = nn.Conv2d(
            in_channels, out_channels, kernel_size, stride=stride, padding=padding, bias=False
        )
        self.bn = nn.BatchNorm2d(out_channels, eps=1e-3)

    def forward(self, x: Tensor) -> Tensor:
        """``(B, C_in, H, W) -> (B, C_out, H', W')``."""
        return F.relu(self.bn(self.conv(x)), inplace=True)


class Inception(nn.Module):
    """One Inception module: four parallel branches concatenated along channels.

    Output channels: ``ch1x1 + ch3x3 + ch5x5 + pool_proj``. Branch 3 uses a 3x3 kernel, as in
    torchvision (its documented deviation from the paper's 5x5).
    """

    def __init__(
        self,
        in_channels: int,
        ch1x1: int,
        ch3x3red: int,
        ch3x3: int,
        ch5x5red: int,
        ch5x5: int,
        pool_proj: int,
    ) -> None:
        super().__init__()
        self.branch1 = BasicConv2d(in_channels, ch1x1, kernel_size=1)
        self.branch2 = nn.Sequential(
            BasicConv2d(in_channels, ch3x3red, kernel_size=1),
            BasicConv2d(ch3x3red, ch3x3, kernel_size=3, padding=1),
        )
        self.branch3 = nn.Sequential(
            BasicConv2d(in_channels, ch5x5red, kernel_size=1),
            BasicConv2d(ch5x5red, ch5x5, kernel_size=3, padding=1),
        )
        self.branch4 = nn.Sequential(
            nn.MaxPool2d(kernel_size=3, stride=1, padding=1, ceil_mode=True),
            BasicConv2d(in_channels, pool_proj, kernel_size=1),
        )

    def forward(self, x: Tensor) -> Tensor:
        """``(B, C_in, H, W) -> (B, C_out, H, W)``."""
        return torch.cat([self.branch1(x), self.branch2(x), self.branch3(x), self.branch4(x)], 1)


class InceptionAux(nn.Module):
    """Auxiliary classifier (training aid only); keys ``conv.*``, ``fc1.*``, ``fc2.*``."""

    def __init__(self, in_channels: int, num_classes: int) -> None:
        super().__init__()
        self.conv = BasicConv2d(in_channels, 128, kernel_size=1)
        self.fc1 = nn.Linear(128 * 4 * 4, 1024)
        self.fc2 = nn.Linear(1024, num_classes)

    def forward(self, x: Tensor) -> Tensor:
        """``(B, C_in, H, W) -> (B, num_classes)``."""
        x = self.conv(F.adaptive_avg_pool2d(x, (4, 4)))
        x = F.relu(self.fc1(torch.flatten(x, 1)), inplace=True)
        x = F.dropout(x, 0.7, training=self.training)
        return self.fc2(x)


# (in, 1x1, 3x3 reduce, 3x3, "5x5" reduce, "5x5", pool proj) per module, from the GoogLeNet paper.
_INCEPTION_CONFIG: dict[str, tuple[int, int, int, int, int, int, int]] = {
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


class GoogLeNet(nn.Module):
    """InceptionV1 with torchvision's ``googlenet`` module names.

    Args:
        num_classes: width of the final ``fc`` layer (torchvision: 1000; here usually 1001).
        aux_logits: build ``aux1``/``aux2`` (their outputs are not used by this project; set it
            only to load a file that holds them without stripping).
        dropout: dropout before ``fc`` (torchvision: 0.2).

    Input: float ``(B, 3, H, W)``, already normalised to ``[-1, 1]``, ``H, W >= 15``.
    Output: logits ``(B, num_classes)``.
    """

    def __init__(
        self, num_classes: int = 1000, aux_logits: bool = False, dropout: float = 0.2
    ) -> None:
        super().__init__()
        self.aux_logits = aux_logits
        self.conv1 = BasicConv2d(3, 64, kernel_size=7, stride=2, padding=3)
        self.maxpool1 = nn.MaxPool2d(3, stride=2, ceil_mode=True)
        self.conv2 = BasicConv2d(64, 64, kernel_size=1)
        self.conv3 = BasicConv2d(64, 192, kernel_size=3, padding=1)
        self.maxpool2 = nn.MaxPool2d(3, stride=2, ceil_mode=True)
        self.inception3a = Inception(*_INCEPTION_CONFIG["inception3a"])
        self.inception3b = Inception(*_INCEPTION_CONFIG["inception3b"])
        self.maxpool3 = nn.MaxPool2d(3, stride=2, ceil_mode=True)
        self.inception4a = Inception(*_INCEPTION_CONFIG["inception4a"])
        self.inception4b = Inception(*_INCEPTION_CONFIG["inception4b"])
        self.inception4c = Inception(*_INCEPTION_CONFIG["inception4c"])
        self.inception4d = Inception(*_INCEPTION_CONFIG["inception4d"])
        self.inception4e = Inception(*_INCEPTION_CONFIG["inception4e"])
        self.maxpool4 = nn.MaxPool2d(2, stride=2, ceil_mode=True)
        self.inception5a = Inception(*_INCEPTION_CONFIG["inception5a"])
        self.inception5b = Inception(*_INCEPTION_CONFIG["inception5b"])
        self.aux1: InceptionAux | None = InceptionAux(512, num_classes) if aux_logits else None
        self.aux2: InceptionAux | None = InceptionAux(528, num_classes) if aux_logits else None
        self.avgpool = nn.AdaptiveAvgPool2d((1, 1))
        self.dropout = nn.Dropout(dropout)
        self.fc = nn.Linear(1024, num_classes)
        self._init_weights()

    def _init_weights(self) -> None:
        # Conv: He (fan-in) init, so a fresh net in eval mode (BN running_var = 1) keeps unit-scale
        # activations. torchvision's std-0.01 init shrinks them ~0.4x per layer until they are
        # float32 denormals, which made CPU inference ~10x slower before any fine-tuning.
        # Linear: torchvision's truncated normal (std 0.01). BN: scale 1, shift 0.
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_in", nonlinearity="relu")
            elif isinstance(m, nn.Linear):
                nn.init.trunc_normal_(m.weight, mean=0.0, std=0.01, a=-2.0, b=2.0)
                nn.init.zeros_(m.bias)
            elif isinstance(m, nn.BatchNorm2d):
                nn.init.ones_(m.weight)
                nn.init.zeros_(m.bias)

    def pooled(self, x: Tensor) -> Tensor:
        """Convolutional trunk and global average pool: ``(B, 3, H, W) -> (B, 1024)``."""
        x = self.maxpool1(self.conv1(x))
        x = self.maxpool2(self.conv3(self.conv2(x)))
        x = self.maxpool3(self.inception3b(self.inception3a(x)))
        x = self.inception4a(x)
        x = self.inception4d(self.inception4c(self.inception4b(x)))
        x = self.maxpool4(self.inception4e(x))
        x = self.inception5b(self.inception5a(x))
        return torch.flatten(self.avgpool(x), 1)

    def forward(self, x: Tensor) -> Tensor:
        """Logits ``(B, num_classes)`` from normalised images ``(B, 3, H, W)``."""
        return self.fc(self.dropout(self.pooled(x)))


def _read_state_dict(path: str | os.PathLike[str]) -> dict[str, Tensor]:
    """Load a torchvision-format state dict from ``path`` with clear errors."""
    path = Path(path)
    if not path.is_file():
        raise WeightsError(f"backbone weights file not found: {path}")
    try:
        obj = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types for truncated / foreign files
        raise WeightsError(
            f"could not read backbone weights file {path}: {type(exc).__name__}: {exc}"
        ) from exc
    if isinstance(obj, dict) and "state_dict" in obj and isinstance(obj["state_dict"], dict):
        obj = obj["state_dict"]
    if not isinstance(obj, dict) or not all(isinstance(v, Tensor) for v in obj.values()):
        raise WeightsError(
            f"backbone weights file {path} does not hold a state dict of tensors "
            f"(got {type(obj).__name__})"
        )
    return obj


def preprocess_images(
    images: Tensor | np.ndarray,
    input_size: tuple[int, int] | None = None,
    device: torch.device | str | None = None,
) -> Tensor:
    """Turn frames into the backbone's input: float32 ``(B, 3, H, W)`` in ``[-1, 1]``.

    Args:
        images: either ``uint8`` RGB frames ``(B, H, W, 3)`` or ``(H, W, 3)`` (numpy or
            torch; mapped by ``x / 127.5 - 1``), or a float tensor ``(B, 3, H, W)`` that is
            already normalised to ``[-1, 1]`` (passed through).
        input_size: ``(H, W)`` to resize to (bilinear); ``None`` keeps the frame size.
        device: where the result lives (default: where ``images`` is; numpy -> CPU).

    Returns:
        ``channels_last`` float32 tensor ``(B, 3, H, W)``.
    """
    x = torch.from_numpy(np.ascontiguousarray(images)) if isinstance(images, np.ndarray) else images
    if not isinstance(x, Tensor):
        raise TypeError(
            f"images must be a numpy array or torch.Tensor, got {type(images).__name__}"
        )
    if device is not None:
        x = x.to(device)
    if x.dtype == torch.uint8:
        if x.ndim == 3:
            x = x.unsqueeze(0)
        if x.ndim != 4 or x.shape[-1] != 3:
            raise ValueError(
                f"uint8 images must have shape (B, H, W, 3) or (H, W, 3), got {tuple(x.shape)}"
            )
        x = x.permute(0, 3, 1, 2).float().div_(127.5).sub_(1.0)
    elif x.is_floating_point():
        if x.ndim != 4 or x.shape[1] != 3:
            raise ValueError(
                f"float images must have shape (B, 3, H, W) in [-1, 1], got {tuple(x.shape)}"
            )
        x = x.float()
    else:
        raise TypeError(f"images must be uint8 (B, H, W, 3) or float (B, 3, H, W), got {x.dtype}")
    if input_size is not None and tuple(x.shape[-2:]) != tuple(input_size):
        x = F.interpolate(x, size=tuple(input_size), mode="bilinear", align_corners=False)
    if min(x.shape[-2:]) < MIN_INPUT_SIZE:
        raise ValueError(
            f"images must be at least {MIN_INPUT_SIZE}x{MIN_INPUT_SIZE} pixels, "
            f"got {tuple(x.shape[-2:])}"
        )
    return x.contiguous(memory_format=torch.channels_last)


class FeatureNet(nn.Module):
    """Fine-tunable feature extractor: GoogLeNet -> 1001 logits -> feature layer -> control.

    ``forward(images)`` gives the control ``(B, action_dim)`` in ``(-1, 1)`` (tanh) for
    supervised fine-tuning on single frames with loss (7); ``features(images)`` gives the
    feature-layer output ``(B, feature_dim)`` that the actor and critic consume.

    Args:
        action_dim: ``d``, width of the control head.
        input_size: side (or ``(H, W)``) the frames are resized to before the backbone;
            the env's 96x96 is used directly by default.
        feature_dim: width of the feature layer (paper: 1001, the size of the logits layer).
        feature_activation: ``"relu"`` (TF-slim ``fully_connected``'s default) or
            ``"none"``; applied to the feature layer's output.
        aux_logits: build torchvision's auxiliary heads (not used in training here).
        dropout: dropout before the logits layer (torchvision: 0.2).

    Weights: without a file the whole network trains from scratch. With
    :meth:`load_backbone_weights`, a torchvision ``googlenet`` state dict (1000 classes)
    initialises the backbone; the 1001-wide logits layer gets the 1000 ImageNet rows at indices
    1..1000 and a fresh row 0, which is TF-slim's layout (index 0 = "background").
    """

    def __init__(
        self,
        action_dim: int,
        input_size: int | Sequence[int] = 96,
        feature_dim: int = NUM_LOGITS,
        feature_activation: str = "relu",
        aux_logits: bool = False,
        dropout: float = 0.2,
    ) -> None:
        super().__init__()
        if action_dim < 1:
            raise ValueError(f"action_dim must be >= 1, got {action_dim}")
        if feature_dim < 1:
            raise ValueError(f"feature_dim must be >= 1, got {feature_dim}")
        if feature_activation not in ("relu", "none"):
            raise ValueError(
                f"feature_activation must be 'relu' or 'none', got {feature_activation!r}"
            )
        size = (input_size, input_size) if isinstance(input_size, int) else tuple(input_size)
        if len(size) != 2 or min(size) < MIN_INPUT_SIZE:
            raise ValueError(
                f"input_size must be an int or (H, W) with sides >= {MIN_INPUT_SIZE}, "
                f"got {input_size!r}"
            )
        self.action_dim = action_dim
        self.feature_dim = feature_dim
        self.input_size: tuple[int, int] = (int(size[0]), int(size[1]))
        self.feature_activation = feature_activation
        self.frozen = False
        self.backbone = GoogLeNet(num_classes=NUM_LOGITS, aux_logits=aux_logits, dropout=dropout)
        self.feature_layer = nn.Linear(NUM_LOGITS, feature_dim)
        self.head = nn.Linear(feature_dim, action_dim)
        self.to(memory_format=torch.channels_last)

    # ------------------------------------------------------------------ forward passes
    def _features_from_input(self, x: Tensor) -> Tensor:
        z = self.feature_layer(self.backbone(x))
        return F.relu(z) if self.feature_activation == "relu" else z

    def forward(self, images: Tensor | np.ndarray) -> Tensor:
        """Control for single frames: ``(B, H, W, 3)`` uint8 or ``(B, 3, H, W)`` float
        -> ``(B, action_dim)`` in ``(-1, 1)``."""
        x = preprocess_images(images, self.input_size, device=self.head.weight.device)
        with compute(self, x):
            out = torch.tanh(self.head(self._features_from_input(x)))
        return out.float()

    def features(self, images: Tensor | np.ndarray, batch_size: int = 64) -> Tensor:
        """Feature-layer output for a batch of frames, ``(B, feature_dim)`` float32.

        Runs in chunks of ``batch_size`` frames. Once :meth:`freeze` was called it runs in eval
        mode under ``torch.no_grad()``; before that it keeps gradients (for fine-tuning).
        """
        if batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch_size}")
        device = self.head.weight.device
        n = images.shape[0] if (images.ndim == 4) else 1
        chunks = []
        with torch.set_grad_enabled(not self.frozen and torch.is_grad_enabled()):
            for start in range(0, max(n, 1), batch_size):
                part = images[start : start + batch_size] if images.ndim == 4 else images
                x = preprocess_images(part, self.input_size, device=device)
                with compute(self, x):
                    chunks.append(self._features_from_input(x).float())
        return torch.cat(chunks, 0)

    # ------------------------------------------------------------------ state
    def freeze(self) -> FeatureNet:
        """Stop training the whole network: no gradients, eval mode (BN statistics fixed)."""
        for p in self.parameters():
            p.requires_grad_(False)
        self.frozen = True
        super().train(False)
        return self

    def train(self, mode: bool = True) -> FeatureNet:
        """As ``nn.Module.train``, except that a frozen net stays in eval mode."""
        return super().train(mode and not self.frozen)

    def load_backbone_weights(self, path: str | os.PathLike[str]) -> None:
        """Initialise the backbone from a torchvision ``googlenet`` state-dict file.

        Accepted: a file written by ``torch.save(model.state_dict(), path)`` for
        ``torchvision.models.googlenet`` (``fc`` 1000 x 1024, with or without ``aux1``/``aux2``,
        optionally nested under a ``"state_dict"`` key), or this class's own backbone
        (``fc`` 1001 x 1024). Auxiliary-head weights are dropped when this net has none.
        The feature layer and head are not touched.

        Raises:
            WeightsError: the file is missing, unreadable, or its keys/shapes do not match
                torchvision's GoogLeNet (the message lists the differences).
        """
        state = dict(_read_state_dict(path))
        if self.backbone.aux1 is None:
            state = {k: v for k, v in state.items() if not k.startswith(("aux1.", "aux2."))}
        fc_w, fc_b = state.get("fc.weight"), state.get("fc.bias")
        if fc_w is not None and fc_b is not None and fc_w.shape[0] == NUM_LOGITS - 1:
            # torchvision's 1000 classes -> TF-slim's 1001: keep a fresh row 0 ("background").
            new_w = self.backbone.fc.weight.detach().clone()
            new_b = self.backbone.fc.bias.detach().clone()
            if fc_w.shape[1:] == new_w.shape[1:]:
                new_w[1:] = fc_w
                new_b[1:] = fc_b
                state["fc.weight"], state["fc.bias"] = new_w, new_b
        expected = self.backbone.state_dict()
        missing = sorted(set(expected) - set(state))
        unexpected = sorted(set(state) - set(expected))
        wrong = sorted(
            f"{k}: file {tuple(state[k].shape)} vs model {tuple(expected[k].shape)}"
            for k in set(state) & set(expected)
            if state[k].shape != expected[k].shape
        )
        if missing or unexpected or wrong:
            parts = []
            if missing:
                parts.append(f"{len(missing)} missing keys (e.g. {missing[:3]})")
            if unexpected:
                parts.append(f"{len(unexpected)} unexpected keys (e.g. {unexpected[:3]})")
            if wrong:
                parts.append(f"{len(wrong)} shape mismatches (e.g. {wrong[:3]})")
            raise WeightsError(
                f"backbone weights file {path} is not a torchvision GoogLeNet state dict: "
                + "; ".join(parts)
            )
        self.backbone.load_state_dict(state, strict=True)
        self.to(memory_format=torch.channels_last)

    def extra_repr(self) -> str:
        """Shown by ``print(net)``."""
        return (
            f"input_size={self.input_size}, feature_dim={self.feature_dim}, "
            f"action_dim={self.action_dim}, frozen={self.frozen}"
        )

    def config(self) -> dict[str, Any]:
        """Constructor arguments, to rebuild the net before loading a checkpoint."""
        return {
            "action_dim": self.action_dim,
            "input_size": list(self.input_size),
            "feature_dim": self.feature_dim,
            "feature_activation": self.feature_activation,
            "aux_logits": self.backbone.aux_logits,
            "dropout": self.backbone.dropout.p,
        }
