"""Plots in the style of the paper's Fig. 3 (reward per epoch) and Fig. 6 (MuJoCo curves)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np


def _by_epoch(results: Sequence[Any]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    epochs = sorted({r.epoch for r in results})
    means = np.array([np.mean([r.total_reward for r in results if r.epoch == e]) for e in epochs])
    stds = np.array([np.std([r.total_reward for r in results if r.epoch == e]) for e in epochs])
    return np.array(epochs), means, stds


def plot_epochs(
    path: Path,
    runs: Mapping[str, Sequence[Any]],
    bot: Sequence[Any],
    title: str = "",
    band: bool = False,
) -> None:
    """Total reward of every test episode per epoch (dots), the epoch means (lines), the bot.

    Args:
        path: PNG file to write.
        runs: label -> test-episode results (objects with ``epoch`` and ``total_reward``).
        bot: the bot's baseline episodes; its mean is drawn as a horizontal line.
        band: shade +- one standard deviation around each mean curve.
    """
    fig, ax = plt.subplots(figsize=(7.5, 4.5), dpi=120)
    for k, (label, results) in enumerate(runs.items()):
        color = f"C{k}"
        ax.scatter([r.epoch for r in results], [r.total_reward for r in results], s=10,
                   color=color, alpha=0.45)
        epochs, means, stds = _by_epoch(results)
        ax.plot(epochs, means, color=color, label=label, lw=1.8)
        if band:
            ax.fill_between(epochs, means - stds, means + stds, color=color, alpha=0.15)
    if bot:
        bot_mean = float(np.mean([r.total_reward for r in bot]))
        ax.axhline(bot_mean, color="k", ls="--", lw=1.2, label=f"bot (mean {bot_mean:.0f})")
    ax.set_xlabel("epoch (0 = pretrained actor)")
    ax.set_ylabel("total reward per test episode")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    tmp = Path(path).with_suffix(".tmp.png")
    fig.savefig(tmp)
    plt.close(fig)
    tmp.replace(path)
