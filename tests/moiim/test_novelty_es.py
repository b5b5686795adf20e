import pytest
import torch

from moiim.novelty_es import ESConfig, centred_ranks, draw_noise, es_step, knn_novelty

D = 16
GAIN = 10.0
FRAMES_PER_ROLLOUT = 50


def describe(vectors):
    """A known map of the parameters: the descriptor is GAIN times the first two coordinates (each vector is
    'rolled out' once, 50 frames)."""
    return GAIN * vectors[:, :2], FRAMES_PER_ROLLOUT * len(vectors)


ARCHIVE = 0.3 * torch.randn(50, 2, generator=torch.Generator().manual_seed(123))  # a cluster around the origin


def novelty_of(theta, config=ESConfig()):
    return knn_novelty(describe(theta[None])[0], ARCHIVE, config.k).item()


def noise(theta, seed, config=ESConfig()):
    return draw_noise(theta, torch.Generator().manual_seed(seed), config)


def start():
    theta = torch.zeros(D)
    theta[:2] = torch.tensor([0.03, 0.01])  # inside the archive's cluster
    return theta


def test_knn_novelty_known_answer():
    archive = torch.tensor([[0.0, 0.0], [1.0, 0.0], [3.0, 0.0]])
    d = torch.tensor([[0.0, 0.0], [0.0, 4.0]])
    torch.testing.assert_close(knn_novelty(d, archive, k=2), torch.tensor([(0 + 1) / 2, (4 + 17 ** 0.5) / 2]))
    # k larger than the archive: the mean over all of it.
    torch.testing.assert_close(knn_novelty(d[:1], archive, k=10), torch.tensor([4.0 / 3.0]))
    with pytest.raises(ValueError, match="empty"):
        knn_novelty(d, torch.zeros(0, 2), k=10)


def test_centred_ranks():
    torch.testing.assert_close(centred_ranks(torch.tensor([3.0, 1.0, 2.0, 10.0, -4.0])),
                               torch.tensor([0.25, -0.25, 0.0, 0.5, -0.5]))


def step_seeing_the_perturbations(config):
    """One seeded ES step from ``start()``: ``theta``, the new vector, the stats and the perturbed vectors."""
    seen = []

    def recording(vectors):
        seen.append(vectors.clone())
        return describe(vectors)

    theta = start()
    new, stats = es_step(theta, recording, ARCHIVE, noise(theta, 0, config), config)
    return theta, new, stats, seen[0]


def test_raw_update_is_algorithm_1_line_4():
    config = ESConfig(population=6, sigma=0.1, lr=0.3)
    theta, new, stats, perturbed = step_seeing_the_perturbations(config)
    eps = (perturbed - theta) / config.sigma
    eta = knn_novelty(describe(perturbed)[0], ARCHIVE, config.k)
    torch.testing.assert_close(new, theta + config.lr / (6 * config.sigma) * (eta[:, None] * eps).sum(0))
    assert stats.mean_novelty == pytest.approx(eta.mean().item())
    assert stats.max_novelty == pytest.approx(eta.max().item())
    assert stats.frames == 6 * FRAMES_PER_ROLLOUT
    assert torch.equal(theta, start())  # the input is left alone


def test_ranked_update_uses_mirrored_pairs_and_centred_ranks():
    config = ESConfig(population=8, sigma=0.1, lr=0.3, update="ranked")
    theta, new, _, perturbed = step_seeing_the_perturbations(config)
    eps = (perturbed - theta) / config.sigma
    torch.testing.assert_close(eps[:4], -eps[4:])  # theta + sigma eps_j and theta - sigma eps_j
    ranks = centred_ranks(knn_novelty(describe(perturbed)[0], ARCHIVE, config.k))
    torch.testing.assert_close(new, theta + config.lr / (8 * config.sigma) * (ranks[:4] - ranks[4:]) @ eps[:4])


@pytest.mark.parametrize("update, min_fraction", [("raw", 0.7), ("ranked", 0.95)])
def test_an_es_step_raises_novelty(update, min_fraction):
    """Defaults (Z = 10, sigma = 0.02, lr = 0.002): from a policy inside the archive's cluster, one step raises
    its novelty for most noise draws and on average (the raw update is noisier), and 20 steps leave the
    cluster."""
    config = ESConfig(update=update)
    theta = start()
    before = novelty_of(theta)
    gains = torch.tensor([novelty_of(es_step(theta, describe, ARCHIVE, noise(theta, seed, config), config)[0])
                          - before for seed in range(40)])
    assert (gains > 0).float().mean() >= min_fraction
    assert gains.mean() > 0

    generator = torch.Generator().manual_seed(0)
    for _ in range(20):
        theta, _ = es_step(theta, describe, ARCHIVE, draw_noise(theta, generator, config), config)
    assert novelty_of(theta) > before + 1.0  # the archive's cluster has a radius of about 0.6


@pytest.mark.parametrize("update", ["raw", "ranked"])
def test_same_generator_seed_same_step(update):
    config = ESConfig(update=update)
    a, stats_a = es_step(start(), describe, ARCHIVE, noise(start(), 4, config), config)
    b, stats_b = es_step(start(), describe, ARCHIVE, noise(start(), 4, config), config)
    c, _ = es_step(start(), describe, ARCHIVE, noise(start(), 5, config), config)
    assert torch.equal(a, b) and stats_a == stats_b
    assert not torch.equal(a, c)


def test_a_describe_that_loses_perturbations_is_refused():
    with pytest.raises(ValueError, match="returned 9 descriptors for 10"):
        es_step(start(), lambda v: describe(v[1:]), ARCHIVE, noise(start(), 0), ESConfig())


@pytest.mark.parametrize("changes, field", [({"population": 1}, "population"), ({"sigma": 0.0}, "sigma"),
                                            ({"lr": float("inf")}, "lr"), ({"k": 0}, "k"),
                                            ({"update": "adam"}, "update"),
                                            ({"population": 9, "update": "ranked"}, "population")])
def test_bad_config_is_refused_with_the_field_named(changes, field):
    with pytest.raises(ValueError, match=f"ESConfig.{field}"):
        ESConfig(**changes)


def test_layer_noise_scale_perturbs_and_steps_each_layer_in_units_of_its_rms_weight():
    from moiim.policy import layer_rms, layer_sizes, n_parameters

    sizes = layer_sizes()
    counts = [i * o + o for i, o in zip(sizes[:-1], sizes[1:])]
    theta = torch.cat([torch.full((n,), value) for n, value in zip(counts, (2.0, -0.5, 0.1, 4.0))])
    torch.testing.assert_close(layer_rms(theta), theta.abs())  # a layer of constant |w| has that RMS
    assert layer_rms(torch.zeros(n_parameters())).min() > 0  # floored: an all-zero layer is still perturbed

    def seen_and_new(noise_scale):
        seen = []

        def recording(vectors):
            seen.append(vectors.clone())
            moved = vectors[:, :1] - theta[:1]  # novelty = 10 + moved: scaling the noise keeps the ranks
            return torch.cat([moved, torch.zeros_like(moved)], dim=1), len(vectors)

        config = ESConfig(population=4, sigma=0.1, lr=0.05, update="ranked", noise_scale=noise_scale)
        new, _ = es_step(theta, recording, torch.tensor([[-10.0, 0.0]]), noise(theta, 0, config), config)
        return seen[0] - theta, new - theta

    absolute_noise, absolute_step = seen_and_new("absolute")
    layer_noise, layer_step = seen_and_new("layer")
    torch.testing.assert_close(layer_noise, absolute_noise * theta.abs())  # the same draws, scaled per layer
    assert absolute_step.abs().mean() > 1e-2  # a real step, so the comparison below says something
    # The same update, scaled per layer (to the rounding of theta + step - theta in float32).
    torch.testing.assert_close(layer_step, absolute_step * theta.abs(), atol=1e-5, rtol=1e-4)
