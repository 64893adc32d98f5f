"""Atomic checkpoint writes and clear errors for unusable files."""

import os

import pytest
import torch

from regq_agent.checkpoint import CheckpointError, load_checkpoint, save_checkpoint


def _state(value=1.0):
    return {"epoch": 2, "model": {"w": torch.full((4, 4), value)}, "alpha": 0.25, "name": "x"}


def test_roundtrip(tmp_path):
    path = tmp_path / "sub" / "ckpt.pt"
    save_checkpoint(_state(), path)
    out = load_checkpoint(path)
    assert out["epoch"] == 2 and out["alpha"] == 0.25 and out["name"] == "x"
    assert torch.equal(out["model"]["w"], torch.ones(4, 4))
    assert [p.name for p in path.parent.iterdir()] == ["ckpt.pt"]  # no temp files left


def test_overwrite_replaces(tmp_path):
    path = tmp_path / "ckpt.pt"
    save_checkpoint(_state(1.0), path)
    save_checkpoint(_state(2.0), path)
    assert load_checkpoint(path)["model"]["w"][0, 0].item() == 2.0


def test_missing_file(tmp_path):
    with pytest.raises(CheckpointError, match=r"nope\.pt.*not found"):
        load_checkpoint(tmp_path / "nope.pt")


def test_truncated_file(tmp_path):
    path = tmp_path / "ckpt.pt"
    save_checkpoint(_state(), path)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match=r"ckpt\.pt.*truncated or corrupt") as info:
        load_checkpoint(path)
    assert info.value.path == path


@pytest.mark.parametrize(
    ("content", "message"),
    [(b"", "empty"), (b"garbage" * 10, "corrupt")],
)
def test_corrupt_or_empty_file(tmp_path, content, message):
    path = tmp_path / "bad.pt"
    path.write_bytes(content)
    with pytest.raises(CheckpointError, match=message):
        load_checkpoint(path)


def test_not_a_dict(tmp_path):
    path = tmp_path / "list.pt"
    torch.save([1, 2], path)
    with pytest.raises(CheckpointError, match="expected a dict"):
        load_checkpoint(path)


def test_numpy_content_gets_a_clear_message(tmp_path):
    import numpy as np

    path = tmp_path / "np.pt"
    save_checkpoint({"a": np.zeros(3)}, path)
    with pytest.raises(CheckpointError, match="store numpy arrays as tensors"):
        load_checkpoint(path)


def test_directory_is_not_a_checkpoint(tmp_path):
    with pytest.raises(CheckpointError, match="not a regular file"):
        load_checkpoint(tmp_path)


class _Unpicklable:
    def __reduce__(self):
        raise RuntimeError("cannot pickle this")


def test_failed_write_leaves_old_checkpoint(tmp_path):
    path = tmp_path / "ckpt.pt"
    save_checkpoint(_state(1.0), path)
    before = path.read_bytes()
    with pytest.raises(RuntimeError, match="cannot pickle"):
        save_checkpoint({"model": torch.zeros(1000), "bad": _Unpicklable()}, path)
    assert path.read_bytes() == before
    assert load_checkpoint(path)["model"]["w"][0, 0].item() == 1.0
    assert sorted(os.listdir(tmp_path)) == ["ckpt.pt"]  # temp file cleaned up


def test_failed_rename_leaves_old_checkpoint(tmp_path, monkeypatch):
    path = tmp_path / "ckpt.pt"
    save_checkpoint(_state(1.0), path)

    def boom(src, dst):
        raise OSError("disk on fire")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError, match="disk on fire"):
        save_checkpoint(_state(5.0), path)
    monkeypatch.undo()
    assert load_checkpoint(path)["model"]["w"][0, 0].item() == 1.0
    assert sorted(os.listdir(tmp_path)) == ["ckpt.pt"]


def test_state_must_be_dict(tmp_path):
    with pytest.raises(TypeError, match="dict"):
        save_checkpoint([1, 2], tmp_path / "x.pt")
    with pytest.raises(TypeError, match="arguments swapped"):
        save_checkpoint(tmp_path / "x.pt", {"a": 1})
