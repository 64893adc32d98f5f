"""The supervised stages of Algorithm 1: feature-network fine-tuning on single frames and the
siamese actor's pretraining, both with loss (7), and the cache of the dataset's frozen features."""

from __future__ import annotations

import copy
import math
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torch import Tensor
from tqdm import tqdm

from regq_agent.losses import supervised_loss
from regq_agent.networks import Actor
from regq_agent.racing.config import RacingConfig
from regq_agent.racing.data import (
    LabelledDataset,
    collect_dataset,
    previous_index,
    save_dataset,
)
from regq_agent.racing.encoders import Encoder, StateEncoder, feature_dtype
from regq_agent.racing.features import FeatureNet

#: The run folder's cache of the supervised dataset's frozen features, for the RL stage.
DATASET_FEATURES = "dataset_features.pt"


# ----------------------------------------------------------------------------------------------
# stage 3: feature network fine-tuning on single frames
# ----------------------------------------------------------------------------------------------
def finetune_features(
    cfg: RacingConfig, net: FeatureNet, data: dict[str, NDArray[Any]], gen: torch.Generator
) -> dict[str, float]:
    """Fit ``net(frame) -> reference action`` with loss (7); 10% of frames held out."""
    device = net.head.weight.device
    frames, labels = data["frames"], torch.from_numpy(data["labels"]).to(device)
    n = len(frames)
    perm = torch.randperm(n, generator=gen).numpy()
    n_val = max(1, n // 10)
    val, train = perm[:n_val], perm[n_val:]
    if cfg.finetune_optimizer == "adam":
        opt: torch.optim.Optimizer = torch.optim.Adam(net.parameters(), lr=cfg.finetune_lr)
    else:
        opt = torch.optim.SGD(net.parameters(), lr=cfg.finetune_lr, momentum=0.9)

    def val_loss() -> float:
        net.eval()
        with torch.no_grad():
            preds = [net(frames[val[i:i + 64]]) for i in range(0, len(val), 64)]
        net.train()
        return float(supervised_loss(torch.cat(preds), labels[val]))

    first_val = val_loss()
    net.train()
    steps = cfg.finetune_epochs * max(1, len(train) // cfg.finetune_batch_size)
    bar = tqdm(range(steps), desc="feature fine-tune", unit="batch")
    for _ in bar:
        batch = train[torch.randint(len(train), (cfg.finetune_batch_size,), generator=gen).numpy()]
        loss = supervised_loss(net(frames[batch]), labels[batch], cfg.supervised_eps)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        bar.set_postfix(loss=f"{loss.item():.3f}")
    return {"val_loss_before": first_val, "val_loss_after": val_loss()}


def compute_features(net: FeatureNet, frames: NDArray[np.uint8], batch: int = 32) -> Tensor:
    """Frozen features of many frames, (N, F) float32."""
    chunks = [net.features(frames[i:i + batch]) for i in
              tqdm(range(0, len(frames), batch), desc="features", unit="batch", leave=False)]
    return torch.cat(chunks)


# ----------------------------------------------------------------------------------------------
# stage 4: supervised actor pretraining
# ----------------------------------------------------------------------------------------------
def pretrain_actor(
    cfg: RacingConfig, actor: Actor, feats: Tensor, data: dict[str, NDArray[Any]],
    gen: torch.Generator,
) -> dict[str, float]:
    """Loss (7) with momentum SGD; the actor ends as the moving average of its parameters."""
    labels = torch.from_numpy(data["labels"]).to(feats.device)
    prev = torch.from_numpy(previous_index(data["is_first"])).to(feats.device)
    opt = torch.optim.SGD(actor.parameters(), lr=cfg.supervised_lr,
                          momentum=cfg.supervised_momentum)
    ema = copy.deepcopy(actor)
    n = len(labels)
    losses = []
    bar = tqdm(range(cfg.pretrain_steps), desc="actor pretraining", unit="step")
    for _ in bar:
        idx = torch.randint(n, (cfg.batch_size,), generator=gen).to(feats.device)
        loss = supervised_loss(actor(feats[idx], feats[prev[idx]]), labels[idx],
                               cfg.supervised_eps)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        # ---- parameter smoothing (Sec. III-A): ema <- (1 - tau) ema + tau theta
        with torch.no_grad():
            for p_ema, p in zip(ema.parameters(), actor.parameters(), strict=True):
                p_ema.lerp_(p, cfg.soft_update)
        losses.append(loss.item())
        bar.set_postfix(loss=f"{loss.item():.3f}")
    actor.load_state_dict(ema.state_dict())
    with torch.no_grad():
        final = float(supervised_loss(actor(feats, feats[prev]), labels, cfg.supervised_eps))
    return {"loss_first": losses[0] if losses else math.nan, "loss_final_ema": final}


# ----------------------------------------------------------------------------------------------
# stage 5: greedy actor-critic epochs
# ----------------------------------------------------------------------------------------------


def dataset_features(cfg: RacingConfig, net: Encoder, out: Path,
                      init_from: Path | None) -> LabelledDataset:
    """The supervised dataset's frozen features: from this run's or ``init_from``'s cache file,
    else recorded again (deterministic) and passed through the frozen network (or the state
    track's encoder)."""
    for folder in (out, init_from):
        if folder is not None and (Path(folder) / DATASET_FEATURES).exists():
            return LabelledDataset(**torch.load(Path(folder) / DATASET_FEATURES))
    data = collect_dataset(cfg)
    dataset = LabelledDataset.build(encode_dataset(net, data), data, feature_dtype(net))
    save_dataset(dataset, out / DATASET_FEATURES)
    return dataset


def encode_dataset(net: Encoder, data: dict[str, NDArray[Any]]) -> Tensor:
    """The features of a recorded dataset (:func:`~regq_agent.racing.data.collect_dataset`'s
    ``frames``, state vectors on the state track), ``(N, F)`` float32."""
    if isinstance(net, StateEncoder):
        return net.encode_sequence(data["frames"], data["actions"], data["is_first"])
    return compute_features(net, data["frames"])
