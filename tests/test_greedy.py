"""Algorithm 1 end to end on a tiny configuration: stages, results files, resume, CLI."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
import torch

from regq_agent.checkpoint import CheckpointError, load_checkpoint
from regq_agent.racing import epoch, greedy
from regq_agent.racing.greedy import CHECKPOINT, previous_index, train
from regq_agent.run import main
from tests.conftest import TINY


def read_metrics(run):
    with (run / "metrics.csv").open() as f:
        return list(csv.DictReader(f))


def test_tiny_pipeline_writes_every_result(tmp_path):
    summary = train(TINY, tmp_path / "run")
    run = tmp_path / "run"
    for name in ("config.json", "metrics.csv", "summary.json", "fig3.png", CHECKPOINT):
        assert (run / name).exists(), name
    rows = read_metrics(run)
    # 1 bot episode + (epochs + 1) test rounds x 2 episodes
    assert len(rows) == 1 + 3 * 2
    assert [int(r["epoch"]) for r in rows] == [-1, 0, 0, 1, 1, 2, 2]
    assert all(int(r["steps"]) == 15 for r in rows[1:])
    saved = json.loads((run / "summary.json").read_text())
    for key in ("bot_mean_return", "bot_max_return", "max_R", "max_mean_R", "pct_max_R",
                "pct_max_mean_R"):
        assert key in saved and saved[key] == summary[key]
    best = max(float(r["total_reward"]) for r in rows[1:])
    assert saved["max_R"] == pytest.approx(best)
    assert saved["pct_max_R"] == pytest.approx(100 * best / saved["bot_max_return"])
    assert saved["samples"] == 3 * 2 * 15
    saved_cfg = json.loads((run / "config.json").read_text())
    assert saved_cfg["epochs"] == 2
    # the run-folder contract: provenance in config.json, a done marker at the end
    assert {"command", "regq_version", "code_version", "torch", "machine", "cpu_id"} <= set(
        saved_cfg["run"])
    assert json.loads((run / "done.json").read_text())["epochs_tested"] == 3


@pytest.mark.slow
def test_killed_run_resumes_to_the_same_results(tmp_path, monkeypatch):
    full = tmp_path / "full"
    train(TINY, full)
    calls = {"n": 0}
    real = epoch.update_critic

    def dying(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 2:  # die inside epoch 1, after epoch 0 was checkpointed
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(epoch, "update_critic", dying)
    broken = tmp_path / "broken"
    with pytest.raises(KeyboardInterrupt):
        train(TINY, broken)
    assert len(read_metrics(broken)) == 1 + 2 * 2  # bot + epochs 0, 1 tested
    monkeypatch.setattr(epoch, "update_critic", real)
    with pytest.raises(FileExistsError, match="--resume"):
        train(TINY, broken)
    train(TINY, broken, resume=True)
    a, b = read_metrics(full), read_metrics(broken)
    assert [r["epoch"] for r in a] == [r["epoch"] for r in b]
    # the resumed run is the same run: every test episode's return, to the last digit
    assert [r["total_reward"] for r in a] == [r["total_reward"] for r in b]
    with (full / "diagnostics.csv").open() as f, (broken / "diagnostics.csv").open() as g:
        assert f.read() == g.read()


def test_a_run_killed_in_its_fine_tune_restarts_that_stage_to_the_same_weights(
        tmp_path, monkeypatch):
    cfg = TINY.replace(stop_after_pretrain=True)
    full, broken = tmp_path / "full", tmp_path / "broken"
    train(cfg, full)
    real = greedy.finetune_features

    def dying(*args, **kwargs):  # the machine stops once the fine-tune has moved the weights
        real(*args, **kwargs)
        raise KeyboardInterrupt

    monkeypatch.setattr(greedy, "finetune_features", dying)
    with pytest.raises(KeyboardInterrupt):
        train(cfg, broken)
    monkeypatch.setattr(greedy, "finetune_features", real)
    train(cfg, broken, resume=True)
    a = torch.load(full / "pretrained.pt", weights_only=False)
    b = torch.load(broken / "pretrained.pt", weights_only=False)
    for part in ("featnet", "actor"):
        assert a[part].keys() == b[part].keys()
        for key in a[part]:
            assert torch.equal(a[part][key], b[part][key]), (part, key)


@pytest.mark.slow
def test_run_killed_in_the_actor_phase_keeps_its_critic_phase(tmp_path, monkeypatch):
    full = tmp_path / "full"
    train(TINY, full)
    calls = {"critic": 0, "actor": 0}
    real_critic, real_actor = epoch.update_critic, epoch.update_actor

    def counted_critic(*args, **kwargs):
        calls["critic"] += 1
        return real_critic(*args, **kwargs)

    def dying_actor(*args, **kwargs):
        calls["actor"] += 1
        if calls["actor"] == 2:  # die in epoch 1's actor phase, its critic phase done
            raise KeyboardInterrupt
        return real_actor(*args, **kwargs)

    monkeypatch.setattr(epoch, "update_critic", counted_critic)
    monkeypatch.setattr(epoch, "update_actor", dying_actor)
    broken = tmp_path / "broken"
    with pytest.raises(KeyboardInterrupt):
        train(TINY, broken)
    assert calls["critic"] == 2
    state = load_checkpoint(broken / CHECKPOINT)["state"]
    assert state["partial_epoch"]["epoch"] == 1 and "critic_loss" in state["partial_epoch"]
    monkeypatch.setattr(epoch, "update_actor", real_actor)
    train(TINY, broken, resume=True)
    assert calls["critic"] == 2  # epoch 1's critic phase was not run again
    a, b = read_metrics(full), read_metrics(broken)
    assert [r["total_reward"] for r in a] == [r["total_reward"] for r in b]
    with (full / "diagnostics.csv").open() as f, (broken / "diagnostics.csv").open() as g:
        assert f.read() == g.read()
    log = json.loads((broken / "summary.json").read_text())["stages"]["epoch_log"]
    assert [e["epoch"] for e in log] == [0, 1, 2]
    assert all("critic_s" in e and "actor_s" in e for e in log[:2])


@pytest.mark.slow
def test_corrupt_checkpoint_and_changed_config_are_refused(tmp_path):
    run = tmp_path / "run"
    train(TINY.replace(epochs=1), run)
    with pytest.raises(ValueError, match="differs in gamma"):
        train(TINY.replace(epochs=1, gamma=0.5), run, resume=True)
    (run / CHECKPOINT).write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match=str(run / CHECKPOINT)):
        train(TINY, run, resume=True)


@pytest.mark.slow
def test_init_from_shares_the_pretrained_actor(tmp_path):
    base = tmp_path / "base"
    train(TINY.replace(stop_after_pretrain=True), base)
    other = tmp_path / "alpha0"
    train(TINY.replace(alpha=0.0, epochs=1), other, init_from=base)
    a = torch.load(base / CHECKPOINT, weights_only=True)
    b = torch.load(other / CHECKPOINT, weights_only=True)
    torch.testing.assert_close(a["featnet"], b["featnet"])
    rows = read_metrics(other)
    assert [int(r["epoch"]) for r in rows] == [-1, 0, 0, 1, 1]


def test_previous_index():
    first = np.array([True, False, False, True, False])
    np.testing.assert_array_equal(previous_index(first), [0, 0, 1, 3, 3])


def test_cli_smoke_and_evaluate(tmp_path, capsys):
    out = tmp_path / "cli"
    args = ["--preset", "smoke", "--out", str(out), "--image-size", "32",
            "--feature-input-size", "32", "--feature-dim", "16", "--dataset-size", "40",
            "--l-testing-episodes", "12", "--epochs", "1", "--n-gd-update-critic", "3",
            "--n-gd-update-actor", "3", "--pretrain-steps", "3", "--actor-hidden", "8",
            "--critic-hidden", "8", "--alpha", "0.1", "--seed", "3"]
    assert main(args) == 0
    assert "of the bot" in capsys.readouterr().out
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["alpha"] == 0.1 and cfg["seed"] == 3 and cfg["preset"] == "smoke"
    video = tmp_path / "drive.mp4"
    assert main(["evaluate", "--run", str(out), "--track", "technical", "--steps", "10",
                 "--episodes", "2", "--video", str(video)]) == 0
    assert video.stat().st_size > 0


@pytest.mark.parametrize("corr_s", [0.0, 1.0])
def test_steering_noise_has_the_stated_std_and_correlation(corr_s):
    x = greedy.steering_noise(np.random.default_rng(0), 40_000, 1, sigma=0.04, corr_s=corr_s)[:, 0]
    assert x.std() == pytest.approx(0.04, rel=0.08)
    lag1 = np.corrcoef(x[:-1], x[1:])[0, 1]
    expected = np.exp(-0.05 / corr_s) if corr_s else 0.0
    assert lag1 == pytest.approx(expected, abs=0.02)


def test_dataset_transitions_enter_the_replay_in_order():
    from regq_agent.racing.replay import FeatureReplayBuffer

    is_first = np.array([1, 0, 0, 0, 1, 0, 0], dtype=bool)  # episodes of 4 and 3 frames
    n = len(is_first)
    data = {"is_first": is_first, "labels": np.arange(n, dtype=np.float32)[:, None] / 10,
            "actions": np.arange(n, dtype=np.float32)[:, None] / 100,
            "rewards": np.arange(n, dtype=np.float32)}
    feats = torch.arange(n, dtype=torch.float32)[:, None].repeat(1, 3)
    buf = FeatureReplayBuffer(20, 3, 1)
    assert greedy.add_dataset_to_replay(buf, feats, data) == 3 + 2
    assert len(buf) == 5
    b = buf.sample(64, torch.Generator().manual_seed(0))
    step = b.feat[:, 0]
    assert set(step.tolist()) == {0.0, 1.0, 2.0, 4.0, 5.0}  # no transition out of a last frame
    torch.testing.assert_close(b.next_feat[:, 0], step + 1)
    torch.testing.assert_close(b.reward, step)
    torch.testing.assert_close(b.action[:, 0], step / 100)
    torch.testing.assert_close(b.ref_action[:, 0], step / 10)
    first = (step == 0) | (step == 4)
    torch.testing.assert_close(b.prev_feat[:, 0], torch.where(first, step, step - 1))
    with pytest.raises(ValueError, match="executed actions and rewards"):
        greedy.add_dataset_to_replay(buf, feats, {"is_first": is_first, "labels": data["labels"]})


@pytest.mark.slow
def test_dataset_in_replay_run(tmp_path):
    cfg = TINY.replace(dataset_in_replay=True, epochs=1)
    data = greedy.collect_dataset(cfg)
    assert np.array_equal(data["actions"], np.clip(data["actions"], -1, 1))
    # the executed steering is the label plus the (non-zero) noise
    assert 0 < np.abs(data["actions"] - data["labels"]).max() < 0.5
    train(cfg, tmp_path / "run")
    ck = torch.load(tmp_path / "run" / CHECKPOINT, weights_only=False)
    # dataset of 48 frames in episodes of 30 + 18 -> 46 transitions, plus 2 rounds x 2 x 15
    assert ck["state"]["dataset_in_replay"] == 46
    assert ck["buffer"]["total"] == 48 + 2 * 2 * 16
