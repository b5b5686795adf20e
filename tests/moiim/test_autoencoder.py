import io
import math

import numpy as np
import pytest
import torch

from mining_env import parallel_env
from moiim.autoencoder import AutoencoderConfig, BehaviourAutoencoder, summarize
from moiim.buffers import TrajectoryBuffer

HEADINGS = (0.0, 0.5 * math.pi, math.pi, 1.5 * math.pi)



def heading_rollouts(n_episodes: int, seed: int):
    """Real trajectories from the reference env (c3, 16 agents, T = 50): every agent keeps one action, a heading
    drawn from 4 (east, north, west, south; jittered by 0.15 rad) at 0.3 of full speed, always working.
    Returns the engine's layout, obs/actions/next_obs (B, T, S, .), utility (B, T, S), and the heading labels
    (B, S)."""
    env = parallel_env("c3")
    rng = np.random.default_rng(seed)
    episodes, labels = [], []
    for episode in range(n_episodes):
        obs, _ = env.reset(seed=seed + episode)
        names = list(env.agents)
        label = rng.integers(len(HEADINGS), size=len(names))
        heading = np.asarray(HEADINGS)[label] + rng.normal(0.0, 0.15, size=len(names))
        action = np.stack([0.3 * np.cos(heading), 0.3 * np.sin(heading), np.ones(len(names))], 1)
        steps = []
        for _ in range(env.config.max_steps):
            before = np.stack([obs[a] for a in names])
            obs, _, _, _, infos = env.step({a: action[i].astype(np.float32) for i, a in enumerate(names)})
            steps.append((before, action, np.stack([obs[a] for a in names]), [infos[a]["utility"] for a in names]))
        episodes.append([np.stack(x) for x in zip(*steps)])
        labels.append(label)
    obs, actions, next_obs, utility = (torch.as_tensor(np.stack(x), dtype=torch.float32) for x in zip(*episodes))
    return obs, actions, next_obs, utility, torch.as_tensor(np.stack(labels))


@pytest.fixture(scope="module")
def real_buffer():
    obs, actions, next_obs, utility, labels = heading_rollouts(12, seed=0)
    assert obs.shape == (12, 50, 16, 20) and utility.shape == (12, 50, 16)
    buffer = TrajectoryBuffer(capacity=400, horizon=50)
    every_agent = torch.zeros(16, dtype=torch.long)  # one buffer for all, to have 192 labelled trajectories
    buffer.add_rollout(obs, actions, next_obs, utility, every_agent, 0)
    return buffer, labels.reshape(-1)


def test_summary_is_window_means_of_symlog_sensors_and_actions():
    t = torch.arange(4, dtype=torch.float32)
    next_obs = (torch.exp(t) - 1)[None, :, None].expand(1, 4, 20)  # symlog gives 0, 1, 2, 3
    actions = torch.stack([t, -t, torch.ones(4)], 1)[None]
    summary = summarize(next_obs, actions, n_windows=2)
    window0 = torch.cat([torch.full((20,), 0.5), torch.tensor([0.5, -0.5, 1.0])])
    window1 = torch.cat([torch.full((20,), 2.5), torch.tensor([2.5, -2.5, 1.0])])
    torch.testing.assert_close(summary, torch.cat([window0, window1])[None])
    negative = summarize(-next_obs, actions, n_windows=2)  # symlog is odd
    torch.testing.assert_close(negative[0, :20], -summary[0, :20])


def test_loss_falls_on_real_trajectories(real_buffer):
    buffer, _ = real_buffer
    ae = BehaviourAutoencoder(seed=0)
    stats = ae.retrain(buffer, steps=400, generator=torch.Generator().manual_seed(0))
    # Centred inputs of variance <= 1 (a deviation below the 0.1 floor gives less): predicting the mean scores <= 1.
    assert 0.3 < stats.loss_before < 1.1
    assert stats.loss_after < 0.6 * stats.loss_before
    again = ae.retrain(buffer, steps=200, generator=torch.Generator().manual_seed(1))
    assert again.loss_before == pytest.approx(stats.loss_after, rel=1e-5)  # same data: warm start, same stats
    assert again.loss_after < again.loss_before


def test_latent_is_standardised_and_carries_the_behaviour(real_buffer):
    buffer, labels = real_buffer
    ae = BehaviourAutoencoder(seed=1)
    ae.retrain(buffer, steps=400, generator=torch.Generator().manual_seed(0))
    stored = buffer.trajectories()
    z = ae.encode(stored.next_obs, stored.actions)
    assert z.shape == (len(buffer), 2)
    torch.testing.assert_close(z.mean(0), torch.zeros(2), atol=1e-4, rtol=0)
    torch.testing.assert_close(z.std(0, correction=0), torch.ones(2), atol=1e-4, rtol=0)
    # Nearest-centroid accuracy of the 4 headings in the 2-D latent: chance is 0.25.
    centroids = torch.stack([z[labels == c].mean(0) for c in range(len(HEADINGS))])
    accuracy = (torch.cdist(z, centroids).argmin(1) == labels).float().mean().item()
    assert accuracy > 0.55


def test_stored_summaries_reproject_like_their_trajectories_after_a_retrain(real_buffer):
    """An archive keeps summaries, not trajectories: after each retrain, encoding them must give what encoding
    the trajectories would."""
    buffer, _ = real_buffer
    stored = buffer.trajectories()
    ae = BehaviourAutoencoder(seed=2)
    kept = ae.summarize(stored.next_obs[:20], stored.actions[:20])
    assert kept.shape == (20, 10 * 23)
    generator = torch.Generator().manual_seed(0)
    for _ in range(2):
        ae.retrain(buffer, steps=30, generator=generator)
        torch.testing.assert_close(ae.encode_summaries(kept), ae.encode(stored.next_obs[:20], stored.actions[:20]),
                                   rtol=0, atol=0)
    with pytest.raises(ValueError, match=r"expected \(N, 230\)"):
        ae.encode_summaries(kept[:, :200])


def test_encode_before_retrain_is_refused():
    ae = BehaviourAutoencoder()
    with pytest.raises(RuntimeError, match="retrain"):
        ae.encode(torch.zeros(2, 50, 20), torch.zeros(2, 50, 3))
    with pytest.raises(ValueError, match="empty"):
        ae.retrain(TrajectoryBuffer(4, 50), 10, torch.Generator())


def test_seeded_retrain_is_deterministic_and_a_checkpoint_continues_identically(real_buffer):
    buffer, _ = real_buffer
    stored = buffer.trajectories()

    def trained(seed):
        ae = BehaviourAutoencoder(AutoencoderConfig(batch_size=64), seed=seed)
        ae.retrain(buffer, steps=50, generator=torch.Generator().manual_seed(5))
        return ae

    a, b = trained(3), trained(3)
    assert torch.equal(a.encode(stored.next_obs, stored.actions), b.encode(stored.next_obs, stored.actions))
    assert not torch.equal(a.encode(stored.next_obs, stored.actions),
                           trained(4).encode(stored.next_obs, stored.actions))

    file = io.BytesIO()
    torch.save(a.state_dict(), file)
    file.seek(0)
    restored = BehaviourAutoencoder(AutoencoderConfig(batch_size=64), seed=99)
    restored.load_state_dict(torch.load(file, weights_only=True))
    assert torch.equal(restored.encode(stored.next_obs, stored.actions), a.encode(stored.next_obs, stored.actions))
    for ae in (a, restored):
        ae.retrain(buffer, steps=20, generator=torch.Generator().manual_seed(6))
    assert torch.equal(restored.encode(stored.next_obs, stored.actions), a.encode(stored.next_obs, stored.actions))


def test_an_input_constant_in_the_buffer_does_not_blow_up_later_codes():
    buffer = TrajectoryBuffer(capacity=64, horizon=10)
    g = torch.Generator().manual_seed(0)
    obs = torch.rand(64, 10, 20, generator=g)
    obs[..., :12] = 0.0  # no other agent ever seen: 12 constant sensors
    actions = torch.rand(64, 10, 3, generator=g)
    buffer.add(obs, actions, obs, torch.rand(64, 10, generator=g))
    ae = BehaviourAutoencoder(AutoencoderConfig(n_windows=5))
    stats = ae.retrain(buffer, steps=30, generator=g)
    assert math.isfinite(stats.loss_after)
    seen = ae.encode(obs, actions)
    crowded = obs.clone()
    crowded[..., :12] = 0.5  # a later trajectory that does meet other agents
    codes = ae.encode(crowded, actions)
    assert torch.isfinite(codes).all() and codes.abs().max() < 100 * seen.abs().max()


@pytest.mark.parametrize("field, value", [("n_windows", 0), ("hidden", ()), ("latent_dim", 1.5), ("lr", 0.0),
                                          ("batch_size", True)])
def test_bad_config_is_refused_with_the_field_named(field, value):
    with pytest.raises(ValueError, match=f"AutoencoderConfig.{field}"):
        AutoencoderConfig(**{field: value})
