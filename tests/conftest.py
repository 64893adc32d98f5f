"""Shared test set-up: headless plotting and the tiny racing config every pipeline test uses."""

from __future__ import annotations

import os

os.environ.setdefault("MPLBACKEND", "Agg")

from regq_agent.racing.presets import PRESETS

#: The racing pipeline at its smallest: 32 px frames, 15-step episodes, 16-wide networks; its
#: closing report.html has no videos (tests/test_report.py makes one with them).
TINY = PRESETS["smoke"].replace(
    image_size=32, feature_input_size=32, feature_dim=16, n_bot_episodes=1, dataset_size=48,
    dataset_episode_steps=30, finetune_epochs=1, finetune_batch_size=8, pretrain_steps=5,
    epochs=2, n_testing_episodes=2, l_testing_episodes=15, n_gd_update_critic=4,
    n_gd_update_actor=4, batch_size=8, replay_capacity=400, actor_hidden=(16,),
    critic_hidden=(16,), torch_threads=1, report_videos=False,
)


def killed_and_resumed(monkeypatch, module, name, cfg, out, call: int = 2) -> None:
    """Train ``cfg`` into ``out`` with ``module.name`` raising ``KeyboardInterrupt`` on its
    ``call``-th call (a kill inside a later epoch, after earlier ones were checkpointed), then
    resume the run to its end with the real function."""
    import pytest

    from regq_agent.racing import greedy

    real, calls = getattr(module, name), {"n": 0}

    def dying(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == call:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(module, name, dying)
    with pytest.raises(KeyboardInterrupt):
        greedy.train(cfg, out)
    monkeypatch.setattr(module, name, real)
    greedy.train(cfg, out, resume=True)
