"""Replay buffers: transition layout, episode boundaries, FIFO eviction, determinism, state."""

import io

import numpy as np
import pytest
import torch

from regq_agent.buffer import TransitionBuffer
from regq_agent.racing.replay import FeatureReplayBuffer


def _episode(ep, steps, f=3):
    """Features encode (episode, step); action = 10*ep + step; ref = -action; reward = step."""
    feats = np.zeros((steps + 1, f), dtype=np.float32)
    feats[:, 0] = ep
    feats[:, 1] = np.arange(steps + 1)
    actions = (10 * ep + np.arange(steps, dtype=np.float32))[:, None]
    return feats, actions, -actions, np.arange(steps, dtype=np.float32)


def _check_batch(b):
    ep, t = b.feat[:, 0], b.feat[:, 1]
    assert torch.equal(b.action[:, 0], 10 * ep + t)
    assert torch.equal(b.ref_action, -b.action)
    assert torch.equal(b.reward, t)
    # next frame: same episode, step t+1
    assert torch.equal(b.next_feat[:, 0], ep) and torch.equal(b.next_feat[:, 1], t + 1)
    # previous frame: step t-1, or the frame itself at an episode start
    assert torch.equal(b.prev_feat[:, 0], ep)
    assert torch.equal(b.prev_feat[:, 1], torch.clamp(t - 1, min=0))
    assert torch.equal(b.prev_action[:, 0], 10 * ep + torch.clamp(t - 1, min=0))
    # next state's previous frame/action are the current ones
    assert torch.equal(b.next_prev_feat, b.feat)
    assert torch.equal(b.next_prev_action, b.action)
    for x in b:
        assert x.dtype == torch.float32


def test_transitions_and_episode_boundaries():
    buf = FeatureReplayBuffer(capacity=100, feature_dim=3, action_dim=1)
    buf.add_episode(*_episode(1, 4))
    buf.add_episode(*_episode(2, 3))
    # 4 + 3 transitions; 5 + 4 rows (final frames stored, but not transition starts)
    assert len(buf) == 7 and buf.num_steps == 9
    b = buf.sample(500, np.random.default_rng(0))
    _check_batch(b)
    # every transition is reachable, final frames (t=4 of ep 1, t=3 of ep 2) never start one
    seen = {(int(e), int(s)) for e, s in zip(b.feat[:, 0], b.feat[:, 1], strict=True)}
    assert seen == {(1, 0), (1, 1), (1, 2), (1, 3), (2, 0), (2, 1), (2, 2)}
    assert b.terminated.sum() == 0


def test_first_frame_previous_is_itself():
    buf = FeatureReplayBuffer(capacity=10, feature_dim=3, action_dim=1)
    buf.add_episode(*_episode(3, 1))
    b = buf.sample(4, np.random.default_rng(1))
    assert torch.equal(b.prev_feat, b.feat)
    assert torch.equal(b.prev_action, b.action)


def test_streaming_api_matches_add_episode():
    a = FeatureReplayBuffer(capacity=20, feature_dim=3, action_dim=1)
    b = FeatureReplayBuffer(capacity=20, feature_dim=3, action_dim=1)
    for ep, steps in ((1, 4), (2, 3)):
        feats, actions, refs, rewards = _episode(ep, steps)
        a.add_episode(feats, actions, refs, rewards)
        b.begin_episode(feats[0])
        for t in range(steps):
            b.add_step(actions[t], refs[t], float(rewards[t]), feats[t + 1])
    sa, sb = a.state_dict(), b.state_dict()
    for key in sa:
        if isinstance(sa[key], torch.Tensor):
            assert torch.equal(sa[key], sb[key]), key
    torch.testing.assert_close(
        a.sample(16, np.random.default_rng(5)).feat, b.sample(16, np.random.default_rng(5)).feat
    )


def test_fifo_eviction_keeps_only_complete_transitions():
    buf = FeatureReplayBuffer(capacity=6, feature_dim=3, action_dim=1)
    buf.add_episode(*_episode(1, 4))  # rows 0..4
    buf.add_episode(*_episode(2, 2))  # rows 5..7 -> rows 0, 1 evicted
    # stored rows: ep1 t=2,3,4 and ep2 t=0,1,2. ep1 t=2 lost its previous frame (t=1):
    # transitions left: ep1 t=3, ep2 t=0, ep2 t=1
    assert buf.num_steps == 6
    assert len(buf) == 3
    b = buf.sample(200, np.random.default_rng(0))
    _check_batch(b)
    seen = {(int(e), int(s)) for e, s in zip(b.feat[:, 0], b.feat[:, 1], strict=True)}
    assert seen == {(1, 3), (2, 0), (2, 1)}


def test_streaming_wraps_around():
    buf = FeatureReplayBuffer(capacity=4, feature_dim=3, action_dim=1)
    feats, actions, refs, rewards = _episode(1, 9)
    buf.begin_episode(feats[0])
    for t in range(9):
        buf.add_step(actions[t], refs[t], float(rewards[t]), feats[t + 1])
    # rows t=6..9 stored; t=6 lost its predecessor, t=9 is the newest: transitions t=7, 8
    assert len(buf) == 2
    b = buf.sample(50, np.random.default_rng(0))
    _check_batch(b)
    assert set(b.feat[:, 1].tolist()) == {7.0, 8.0}


def test_terminated_flag():
    buf = FeatureReplayBuffer(capacity=10, feature_dim=3, action_dim=1)
    buf.add_episode(*_episode(1, 2), terminated=True)
    b = buf.sample(50, np.random.default_rng(0))
    # only the last transition (t=1) reaches the terminal frame
    assert torch.equal(b.terminated, (b.feat[:, 1] == 1).float())
    feats = _episode(2, 1)[0]
    buf.begin_episode(feats[0])
    buf.add_step([0.0], [0.0], 1.0, feats[1], terminated=True)
    with pytest.raises(RuntimeError, match="begin_episode"):
        buf.add_step([0.0], [0.0], 1.0, feats[1])


def test_float16_storage_and_bytes_per_step():
    buf = FeatureReplayBuffer(capacity=1000, feature_dim=1001, action_dim=1)
    # 1001 features * 2 bytes + action 4 + ref action 4 + reward 4 + 3 flag bytes = 2017
    assert buf.bytes_per_step == 2017
    assert buf.nbytes == 1000 * 2017
    assert buf._feat.dtype == torch.float16
    x = np.full((2, 1001), 1.0 / 3.0, dtype=np.float32)
    buf.add_episode(x, np.zeros((1, 1)), np.zeros((1, 1)), np.zeros(1))
    b = buf.sample(1, np.random.default_rng(0))
    assert b.feat.dtype == torch.float32
    assert abs(b.feat[0, 0].item() - 1 / 3) < 1e-3  # float16 precision


def test_sampling_is_deterministic():
    buf = FeatureReplayBuffer(capacity=50, feature_dim=3, action_dim=1)
    buf.add_episode(*_episode(1, 20))
    b1 = buf.sample(8, np.random.default_rng(42))
    b2 = buf.sample(8, np.random.default_rng(42))
    assert torch.equal(b1.feat, b2.feat)
    t1 = buf.sample(8, torch.Generator().manual_seed(3))
    t2 = buf.sample(8, torch.Generator().manual_seed(3))
    assert torch.equal(t1.feat, t2.feat)
    with pytest.raises(TypeError, match="generator"):
        buf.sample(8, generator=42)


def test_state_dict_roundtrip_through_torch_save():
    buf = FeatureReplayBuffer(capacity=6, feature_dim=3, action_dim=1)
    buf.add_episode(*_episode(1, 4))
    buf.add_episode(*_episode(2, 2))
    f = io.BytesIO()
    torch.save(buf.state_dict(), f)
    f.seek(0)
    state = torch.load(f, weights_only=True)  # plain tensors and numbers only
    other = FeatureReplayBuffer(capacity=6, feature_dim=3, action_dim=1)
    other.load_state_dict(state)
    assert len(other) == len(buf) and other.num_steps == buf.num_steps
    for x, y in zip(
        buf.sample(30, np.random.default_rng(9)),
        other.sample(30, np.random.default_rng(9)),
        strict=True,
    ):
        assert torch.equal(x, y)
    # adding after restore continues the ring exactly as the original would
    buf.add_episode(*_episode(3, 1))
    other.add_episode(*_episode(3, 1))
    assert torch.equal(buf.state_dict()["feat"], other.state_dict()["feat"])
    with pytest.raises(ValueError, match="capacity"):
        FeatureReplayBuffer(capacity=7, feature_dim=3, action_dim=1).load_state_dict(state)


@pytest.mark.parametrize(
    "call",
    [
        lambda b: b.add_episode(np.zeros((3, 4)), np.zeros((2, 1)), np.zeros((2, 1)), np.zeros(2)),
        lambda b: b.add_episode(np.zeros((3, 3)), np.zeros((3, 1)), np.zeros((2, 1)), np.zeros(2)),
        lambda b: b.add_episode(np.zeros((1, 3)), np.zeros((0, 1)), np.zeros((0, 1)), np.zeros(0)),
        lambda b: b.add_episode(
            np.full((3, 3), np.nan), np.zeros((2, 1)), np.zeros((2, 1)), np.zeros(2)
        ),
        lambda b: b.add_episode(
            np.zeros((3, 3)), np.full((2, 1), np.inf), np.zeros((2, 1)), np.zeros(2)
        ),
        lambda b: b.begin_episode(np.zeros(5)),
        lambda b: b.sample(0),
        lambda b: b.add_episode(
            np.zeros((30, 3)), np.zeros((29, 1)), np.zeros((29, 1)), np.zeros(29)
        ),
    ],
)
def test_bad_input_raises(call):
    buf = FeatureReplayBuffer(capacity=10, feature_dim=3, action_dim=1)
    buf.add_episode(*_episode(1, 2))
    with pytest.raises(ValueError):
        call(buf)


def test_empty_buffer_sample_raises():
    with pytest.raises(ValueError, match="empty"):
        FeatureReplayBuffer(capacity=10, feature_dim=3).sample(4)
    with pytest.raises(ValueError, match="empty"):
        TransitionBuffer(capacity=10, obs_dim=2, action_dim=1).sample(4)


# ------------------------------------------------------------------------ TransitionBuffer
def _fill(buf, start, n):
    for i in range(start, start + n):
        buf.add([i, -i], [i / 100], [-i / 100], float(i), [i + 1, -i - 1], i % 5 == 4)


def test_transition_buffer_add_sample():
    buf = TransitionBuffer(capacity=10, obs_dim=2, action_dim=1)
    _fill(buf, 0, 7)
    assert len(buf) == 7
    b = buf.sample(64, np.random.default_rng(0))
    assert b.obs.shape == (64, 2) and b.action.shape == (64, 1) and b.reward.shape == (64,)
    assert torch.equal(b.next_obs[:, 0], b.obs[:, 0] + 1)
    assert torch.equal(b.reward, b.obs[:, 0])
    assert torch.equal(b.done, (b.reward % 5 == 4).float())
    assert all(x.dtype == torch.float32 for x in b)
    assert buf.obs.dtype == np.float32


def test_transition_buffer_fifo_and_extend():
    buf = TransitionBuffer(capacity=5, obs_dim=2, action_dim=1)
    _fill(buf, 0, 8)  # 0..7 added; 3..7 kept
    assert len(buf) == 5
    assert sorted(buf.reward.tolist()) == [3.0, 4.0, 5.0, 6.0, 7.0]
    n = 7  # more than capacity at once: the newest 5 survive
    obs = np.stack([np.arange(10, 10 + n), -np.arange(10, 10 + n)], 1)
    buf.extend(obs, np.zeros((n, 1)), np.zeros((n, 1)), np.arange(10, 10 + n), obs + 1, np.zeros(n))
    assert sorted(buf.reward.tolist()) == [12.0, 13.0, 14.0, 15.0, 16.0]
    with pytest.raises(ValueError, match="action"):
        buf.add([0, 0], [0, 0], [0], 0.0, [0, 0], False)
    with pytest.raises(ValueError, match="NaN"):
        buf.add([np.nan, 0], [0], [0], 0.0, [0, 0], False)


def test_transition_buffer_determinism_and_state():
    buf = TransitionBuffer(capacity=8, obs_dim=2, action_dim=1)
    _fill(buf, 0, 11)
    a = buf.sample(5, torch.Generator().manual_seed(1))
    b = buf.sample(5, torch.Generator().manual_seed(1))
    assert torch.equal(a.obs, b.obs)
    f = io.BytesIO()
    torch.save(buf.state_dict(), f)
    f.seek(0)
    other = TransitionBuffer(capacity=8, obs_dim=2, action_dim=1)
    other.load_state_dict(torch.load(f, weights_only=True))
    _fill(buf, 11, 3)
    _fill(other, 11, 3)
    assert np.array_equal(buf.obs, other.obs) and len(other) == 8
    assert buf.nbytes == 8 * (2 + 1 + 1 + 1 + 2 + 1) * 4
    with pytest.raises(ValueError, match="obs_dim"):
        TransitionBuffer(capacity=8, obs_dim=3, action_dim=1).load_state_dict(buf.state_dict())
