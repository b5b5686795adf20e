import io

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import chisquare

from moiim.buffers import TrajectoryBuffer


def coded(ids, horizon):
    """Trajectories whose every value encodes (trajectory id, step): obs = 100 id + t, actions = -obs,
    next_obs = obs + 0.5, utility = 1000 + obs, so a sampled transition says where it came from."""
    ids = torch.as_tensor(ids, dtype=torch.float64)
    code = 100 * ids[:, None] + torch.arange(horizon, dtype=torch.float64)  # (n, T)
    obs = code[..., None].expand(-1, -1, 20)
    return obs, -code[..., None].expand(-1, -1, 3), obs + 0.5, 1000 + code


def stored_ids(buffer):
    return (buffer.trajectories().obs[:, 0, 0] / 100).round().long().tolist()


def test_cyclic_overwrite_keeps_the_newest_in_order():
    buffer = TrajectoryBuffer(capacity=3, horizon=2, dtype=torch.float64)
    for ids in ([0, 1], [2, 3], [4]):
        buffer.add(*coded(ids, 2))
    assert len(buffer) == 3 and buffer.n_transitions == 6
    assert stored_ids(buffer) == [2, 3, 4]


@settings(max_examples=60, deadline=None)
@given(capacity=st.integers(1, 6), batches=st.lists(st.integers(0, 8), max_size=6))
def test_contents_are_the_last_capacity_trajectories(capacity, batches):
    buffer = TrajectoryBuffer(capacity=capacity, horizon=3, dtype=torch.float64)
    added = []
    for n in batches:
        ids = list(range(len(added), len(added) + n))
        buffer.add(*coded(ids, 3))
        added += ids
    assert stored_ids(buffer) == added[max(0, len(added) - capacity):]
    traj = buffer.trajectories()
    expected = coded(stored_ids(buffer), 3)
    for got, want in zip(traj, expected):
        assert torch.equal(got, want)


def test_sampled_transitions_are_stored_ones_with_the_end_flag_at_the_last_step():
    horizon = 5
    buffer = TrajectoryBuffer(capacity=4, horizon=horizon, dtype=torch.float64)
    buffer.add(*coded(range(6), horizon))  # holds trajectories 2..5
    batch = buffer.transitions(buffer.draw(2000, torch.Generator().manual_seed(0)))
    code = batch.obs[:, 0]
    ids, t = (code // 100).long(), (code % 100).long()
    assert set(ids.tolist()) == {2, 3, 4, 5}
    assert torch.equal(batch.obs, code[:, None].expand(-1, 20))
    assert torch.equal(batch.actions, -code[:, None].expand(-1, 3))
    assert torch.equal(batch.next_obs, batch.obs + 0.5)
    assert torch.equal(batch.utility, 1000 + code)
    assert torch.equal(batch.last, t == horizon - 1)
    assert batch.last.any() and not batch.last.all()


def test_transitions_are_drawn_uniformly():
    horizon, capacity, draws = 5, 4, 40_000
    buffer = TrajectoryBuffer(capacity=capacity, horizon=horizon, dtype=torch.float64)
    buffer.add(*coded(range(7), horizon))
    code = buffer.transitions(buffer.draw(draws, torch.Generator().manual_seed(1))).obs[:, 0].long()
    cell = (code // 100 - 3) * horizon + code % 100  # 0 .. capacity * horizon - 1
    counts = torch.bincount(cell, minlength=capacity * horizon)
    assert len(counts) == capacity * horizon
    assert chisquare(counts.numpy()).pvalue > 1e-3


def test_indices_drawn_for_a_fuller_buffer_are_read_once_it_is_filled():
    buffer = TrajectoryBuffer(capacity=4, horizon=3, dtype=torch.float64)
    buffer.add(*coded([0], 3))
    indices = buffer.draw(500, torch.Generator().manual_seed(0), size=buffer.size_after(5))
    assert torch.equal(indices, TrajectoryBuffer(capacity=4, horizon=3).draw(500, torch.Generator().manual_seed(0),
                                                                             size=4))
    with pytest.raises(ValueError, match="past the 3 stored"):
        buffer.transitions(indices)
    buffer.add(*coded(range(1, 6), 3))
    assert set((buffer.transitions(indices).obs[:, 0] // 100).long().tolist()) == {2, 3, 4, 5}


def test_add_rollout_takes_the_agents_of_one_class_episode_major():
    b, horizon, s = 2, 3, 4
    classes = torch.tensor([[0, 1, 1, 2], [1, 0, 2, 1]])
    ids = torch.arange(b * s).reshape(b, s)  # agent (episode e, slot j) has id 4 e + j
    code = 100 * ids[:, None, :].double() + torch.arange(horizon, dtype=torch.float64)[None, :, None]  # (B, T, S)
    obs = code[..., None].expand(-1, -1, -1, 20)
    buffer = TrajectoryBuffer(capacity=10, horizon=horizon, dtype=torch.float64)
    buffer.add_rollout(obs, -code[..., None].expand(-1, -1, -1, 3), obs + 0.5, 1000 + code, classes, 1)
    assert stored_ids(buffer) == [1, 2, 4, 7]
    assert torch.equal(buffer.trajectories().utility, 1000 + code.movedim(2, 1)[classes == 1])

    same_for_all = TrajectoryBuffer(capacity=10, horizon=horizon, dtype=torch.float64)
    same_for_all.add_rollout(obs, -code[..., None].expand(-1, -1, -1, 3), obs + 0.5, 1000 + code,
                             torch.tensor([0, 1, 1, 2]), 1)
    assert stored_ids(same_for_all) == [1, 2, 5, 6]


def test_one_add_larger_than_the_capacity_keeps_its_tail():
    buffer = TrajectoryBuffer(capacity=3, horizon=2, dtype=torch.float64)
    buffer.add(*coded([0], 2))
    buffer.add(*coded(range(1, 8), 2))
    assert stored_ids(buffer) == [5, 6, 7]
    buffer.add(*coded([8], 2))
    assert stored_ids(buffer) == [6, 7, 8]


def test_stored_data_carry_no_autograd_graph():
    buffer = TrajectoryBuffer(capacity=2, horizon=3)
    obs, actions, next_obs, utility = (x.float().requires_grad_() for x in coded([0], 3))
    buffer.add(obs, actions, next_obs, utility)
    assert not any(x.requires_grad for x in buffer.transitions(buffer.draw(4, torch.Generator())))


def test_same_generator_seed_same_minibatches():
    buffer = TrajectoryBuffer(capacity=8, horizon=4)
    buffer.add(*coded(range(8), 4))
    first = buffer.transitions(buffer.draw(64, torch.Generator().manual_seed(7)))
    again = buffer.transitions(buffer.draw(64, torch.Generator().manual_seed(7)))
    assert all(torch.equal(x, y) for x, y in zip(first, again))


def test_state_dict_round_trip_through_a_weights_only_file():
    buffer = TrajectoryBuffer(capacity=5, horizon=3)
    buffer.add(*coded(range(7), 3))
    file = io.BytesIO()
    torch.save(buffer.state_dict(), file)
    file.seek(0)
    restored = TrajectoryBuffer(capacity=5, horizon=3)
    restored.load_state_dict(torch.load(file, weights_only=True))
    assert stored_ids(restored) == stored_ids(buffer) == [2, 3, 4, 5, 6]
    for original in (buffer, restored):  # both go on identically: same next slot
        original.add(*coded([9], 3))
    assert stored_ids(restored) == stored_ids(buffer)
    a = buffer.transitions(buffer.draw(32, torch.Generator().manual_seed(3)))
    b = restored.transitions(restored.draw(32, torch.Generator().manual_seed(3)))
    assert all(torch.equal(x, y) for x, y in zip(a, b))
    with pytest.raises(ValueError, match="capacity 5"):
        TrajectoryBuffer(capacity=4, horizon=3).load_state_dict(buffer.state_dict())


def test_bad_input_is_refused_with_the_field_named():
    with pytest.raises(ValueError, match="capacity=0"):
        TrajectoryBuffer(capacity=0, horizon=3)
    with pytest.raises(ValueError, match="horizon"):
        TrajectoryBuffer(capacity=2, horizon=2.5)
    buffer = TrajectoryBuffer(capacity=2, horizon=3)
    with pytest.raises(ValueError, match="empty"):
        buffer.transitions(buffer.draw(4, torch.Generator()))
    obs, actions, next_obs, utility = coded([0, 1], 3)
    with pytest.raises(ValueError, match=r"actions has shape \(2, 3, 20\)"):
        buffer.add(obs, obs, next_obs, utility)
    with pytest.raises(ValueError, match="utility holds 1 trajectories"):
        buffer.add(obs, actions, next_obs, utility[:1])


def test_recent_states_are_the_newest_trajectories_newest_first():
    buffer = TrajectoryBuffer(capacity=3, horizon=2, dtype=torch.float64)
    for ids in ([0, 1], [2, 3], [4]):
        buffer.add(*coded(ids, 2))
    states = buffer.recent_states(3)
    assert states.shape == (3, 20)
    assert states[:, 0].tolist() == [400, 401, 300]  # trajectory 4's steps 0, 1, then trajectory 3's step 0
    assert buffer.recent_states(100).shape == (6, 20)  # no more than is stored
