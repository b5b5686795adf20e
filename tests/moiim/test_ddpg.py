import io

import pytest
import torch

from moiim.buffers import TrajectoryBuffer
from moiim.ddpg import DDPGConfig, DDPGLearner
from moiim.policy import random_vectors, vector_to_actor

STEP = 0.25



def reach_buffer(n: int, horizon: int, seed: int) -> TrajectoryBuffer:
    """A one-dimensional reach task in the env's shapes: sensor 0 is a position x in [-1, 1] (the other 19 read
    0), action 0 moves it, ``x' = clip(x + 0.25 a_0)``, and the utility is ``-|x'|``. The data are random
    actions (DDPG learns offline), so the optimal policy, ``a_0 = -clip(x / 0.25, -1, 1)``, is never shown."""
    g = torch.Generator().manual_seed(seed)
    x = torch.rand(n, generator=g) * 2 - 1
    steps = []
    for _ in range(horizon):
        action = torch.rand(n, 3, generator=g) * 2 - 1
        moved = (x + STEP * action[:, 0]).clamp(-1, 1)
        obs, next_obs = torch.zeros(n, 20), torch.zeros(n, 20)
        obs[:, 0], next_obs[:, 0] = x, moved
        steps.append((obs, action, next_obs, -moved.abs()))
        x = moved
    buffer = TrajectoryBuffer(capacity=n, horizon=horizon)
    buffer.add(*(torch.stack(parts, dim=1) for parts in zip(*steps)))
    return buffer


def reach_error(vector: torch.Tensor) -> float:
    """Mean |a_0 - a_0*| over positions in [-0.9, 0.9]."""
    xs = torch.linspace(-0.9, 0.9, 19)
    obs = torch.zeros(19, 20)
    obs[:, 0] = xs
    with torch.no_grad():
        action = vector_to_actor(vector)(obs)[:, 0]
    return (action - (-(xs / STEP).clamp(-1, 1))).abs().mean().item()


@pytest.fixture(scope="module")
def buffer():
    return reach_buffer(200, 10, seed=0)


def test_ddpg_learns_the_one_dimensional_reach(buffer):
    start = random_vectors(1, torch.Generator().manual_seed(0))[0]
    learner = DDPGLearner(seed=0)
    assert reach_error(start) > 0.5
    minibatches = learner.draw_minibatches(buffer, 600, torch.Generator().manual_seed(0))
    vector, stats = learner.train(buffer, minibatches, start_from=start)
    assert reach_error(vector) < 0.1
    assert stats.q_mean < 0  # every utility is <= 0


def test_zero_steps_return_the_start_vector_and_none_continues(buffer):
    start = random_vectors(1, torch.Generator().manual_seed(1))[0]
    learner = DDPGLearner(seed=0)
    same, stats = learner.train(buffer, [], start_from=start)
    assert torch.equal(same, start)
    assert all(v != v for v in stats)  # NaN: no step was taken
    first, _ = learner.train(buffer, learner.draw_minibatches(buffer, 5, torch.Generator().manual_seed(2)))
    assert not torch.equal(first, start)
    second, _ = learner.train(buffer, [])  # start_from=None: where it stopped
    assert torch.equal(second, first)


def test_seeded_training_is_deterministic_and_a_checkpoint_continues_identically(buffer):
    start = random_vectors(1, torch.Generator().manual_seed(3))[0]

    def trained(seed):
        learner = DDPGLearner(DDPGConfig(batch_size=32), seed=seed)
        learner.train(buffer, learner.draw_minibatches(buffer, 20, torch.Generator().manual_seed(7)), start_from=start)
        return learner

    a, b = trained(0), trained(0)
    assert torch.equal(a.actor_vector(), b.actor_vector())
    assert not torch.equal(a.actor_vector(), trained(1).actor_vector())  # another critic init

    file = io.BytesIO()
    torch.save(a.state_dict(), file)
    file.seek(0)
    restored = DDPGLearner(DDPGConfig(batch_size=32), seed=42)
    restored.load_state_dict(torch.load(file, weights_only=True))
    results = [learner.train(buffer, learner.draw_minibatches(buffer, 10, torch.Generator().manual_seed(8)))[0]
               for learner in (a, restored)]
    assert torch.equal(results[0], results[1])


@pytest.mark.parametrize("end_is_terminal, expected_q", [(False, 2.0), (True, 1.0)])
def test_the_end_flag_stops_the_backup_only_when_asked(end_is_terminal, expected_q):
    """Utility 1 on every step, gamma = 0.5, one-step trajectories (every transition is the last): bootstrapping
    through the truncation gives Q = 1 / (1 - gamma) = 2, stopping at the end gives Q = 1."""
    n = 64
    g = torch.Generator().manual_seed(0)
    obs = torch.rand(n, 1, 20, generator=g)
    buffer = TrajectoryBuffer(capacity=n, horizon=1)
    buffer.add(obs, torch.rand(n, 1, 3, generator=g) * 2 - 1, torch.rand(n, 1, 20, generator=g), torch.ones(n, 1))
    learner = DDPGLearner(DDPGConfig(gamma=0.5, tau=0.05, critic_lr=1e-3, batch_size=64,
                                     end_is_terminal=end_is_terminal))
    learner.train(buffer, learner.draw_minibatches(buffer, 600, g))
    _, stats = learner.train(buffer, learner.draw_minibatches(buffer, 50, g))
    # Bootstrapped, DDPG settles about 7 % high: the actor picks the next action where the target critic errs
    # upwards (the overestimation TD3 was made against). Either way 1 and 2 are far apart.
    assert stats.q_mean == pytest.approx(expected_q, abs=0.25)


def test_the_action_penalty_pulls_the_actor_off_saturation_where_the_critic_is_flat():
    """Where the utility does not depend on the action, the critic's slope in the action is noise, and the
    actor follows it to one end of its tanh; with ``action_l2`` it settles near 0 instead."""
    g = torch.Generator().manual_seed(0)
    n = 200
    buffer = TrajectoryBuffer(capacity=n, horizon=1)
    buffer.add(torch.rand(n, 1, 20, generator=g), torch.rand(n, 1, 3, generator=g) * 2 - 1,
               torch.rand(n, 1, 20, generator=g), torch.ones(n, 1))
    start = random_vectors(1, torch.Generator().manual_seed(0))[0]
    obs = torch.rand(100, 20, generator=g)
    sizes = {}
    for action_l2 in (0.0, 1.0):
        learner = DDPGLearner(DDPGConfig(action_l2=action_l2, actor_lr=1e-3), seed=0)
        vector, _ = learner.train(buffer, learner.draw_minibatches(buffer, 300, torch.Generator().manual_seed(0)),
                                  start_from=start)
        with torch.no_grad():
            sizes[action_l2] = vector_to_actor(vector)(obs).abs().mean().item()
    assert sizes[0.0] > 0.5 and sizes[1.0] < 0.1, sizes


@pytest.mark.parametrize("changes, field", [({"gamma": 1.0}, "gamma"), ({"tau": 0.0}, "tau"),
                                            ({"actor_lr": -1e-3}, "actor_lr"), ({"batch_size": 0}, "batch_size"),
                                            ({"critic_hidden": (64, 0)}, "critic_hidden"),
                                            ({"end_is_terminal": 1}, "end_is_terminal"),
                                            ({"action_l2": -1.0}, "action_l2")])
def test_bad_config_is_refused_with_the_field_named(changes, field):
    with pytest.raises(ValueError, match=f"DDPGConfig.{field}"):
        DDPGConfig(**changes)


def test_a_vector_of_the_wrong_size_is_refused(buffer):
    with pytest.raises(ValueError, match="parameters"):
        DDPGLearner().train(buffer, [], start_from=torch.zeros(10))
