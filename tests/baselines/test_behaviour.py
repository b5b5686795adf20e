"""MO-AIM's behaviour space (baselines.behaviour): the PCA projection, the unstructured archive, descriptors."""

import numpy as np
import pytest
import torch

from baselines.behaviour import describe, fit_pca, island_layout, unstructured_archive
from mining_env.config import Layout, layout_for_seed, make_config
from moiim.policy import n_parameters


def test_pca_is_the_eigenbasis_of_the_sample_covariance():
    rng = np.random.default_rng(0)
    rotation, _ = np.linalg.qr(rng.normal(size=(5, 5)))
    data = rng.normal(size=(400, 5)) * [4.0, 2.0, 1.0, 0.5, 0.1] @ rotation.T + rng.normal(size=5)
    pca = fit_pca(data, k=2)
    eigenvalues, eigenvectors = np.linalg.eigh(np.cov(data.T, bias=True))
    top = eigenvectors[:, ::-1][:, :2].T
    np.testing.assert_allclose(np.abs((pca.components * top).sum(axis=1)), 1.0, atol=1e-9)
    np.testing.assert_allclose(pca.variance, eigenvalues[::-1][:2], rtol=1e-9)
    np.testing.assert_allclose(pca.components @ pca.components.T, np.eye(2), atol=1e-12)
    np.testing.assert_allclose(pca.project(data), (data - data.mean(axis=0)) @ pca.components.T, atol=1e-12)
    np.testing.assert_allclose(pca.project(data).var(axis=0), pca.variance, rtol=1e-9)
    assert pca.spread == pytest.approx(np.sqrt(eigenvalues[-2:].sum()))
    again = fit_pca(data[::-1].copy(), k=2)  # the same data in another order: the same space, signs included
    np.testing.assert_allclose(again.components, pca.components, atol=1e-9)


def test_pca_of_points_on_a_line_projects_them_onto_it():
    u = np.array([3.0, -4.0, 0.0]) / 5
    t = np.array([-2.0, 0.5, 1.0, 4.0])
    pca = fit_pca(t[:, None] * u + [1.0, 2.0, 3.0], k=2)
    assert np.allclose(pca.components[0], -u)  # its largest entry (-4/5) made positive
    np.testing.assert_allclose(pca.project(t[:, None] * u + [1.0, 2.0, 3.0])[:, 0], -(t - t.mean()), atol=1e-12)
    assert pca.variance[1] == pytest.approx(0.0, abs=1e-20)
    one = fit_pca(np.ones((1, 4)), k=2)  # a data set of one: a space of zeros, no error
    assert np.array_equal(one.project(np.ones((2, 4))), np.zeros((2, 2)))
    with pytest.raises(ValueError, match="descriptors"):
        fit_pca(np.array([[np.nan, 1.0]]))


def test_unstructured_archive_keeps_the_higher_utility_where_two_overlap():
    points = np.array([[0, 0], [0.05, 0], [1, 0], [1, 0.02], [3, 3]], dtype=float)
    quality = np.array([1.0, 2.0, 5.0, 4.0, 0.0])
    assert unstructured_archive(points, quality, 0.1, 10).tolist() == [2, 1, 4]
    assert unstructured_archive(points, quality, 0.1, 2).tolist() == [2, 1]
    assert unstructured_archive(points, quality, 0.0, 10).tolist() == [2, 3, 1, 0, 4]
    assert unstructured_archive(points, quality, 10.0, 10).tolist() == [2]
    ties = unstructured_archive(np.zeros((3, 2)), np.zeros(3), 0.0, 10)
    assert ties.tolist() == [0]  # coincident points are one behaviour; the first of equal utility stays


def test_descriptors_and_utility_of_agents_that_stay_put():
    config = make_config("c3").replace(allow_unreachable=True)
    layout = Layout(ore_positions=[(50, 50), (90, 90)], ore_types=[0, 1], ore_values=[5.0, 3.0],
                    ore_radii=[8.0, 4.0], agent_classes=[0, 0], agent_starts=[(50, 50), (53, 54)],
                    obs_radii=[12.0, 12.0])
    still = torch.zeros(2, n_parameters())  # tanh(0) = 0: no move, no work
    behaviour = describe(config, layout, still)
    assert behaviour.frames == 2 * 50 and behaviour.descriptors.shape == (2, 100)
    expected = np.tile([5.0 / 100, 2.5 / 100], 50)  # closest agent 5 away; ores 0 and 5 away, mean 2.5
    np.testing.assert_allclose(behaviour.descriptors, [expected, expected], atol=1e-6)
    # both rovers in the iron's radius: lambda_0 * v = 0.7 * 5 each step, over 50 steps
    np.testing.assert_allclose(behaviour.utility, [0.7 * 5 * 50] * 2, rtol=1e-6)


def test_an_island_is_the_layout_with_one_class_alone():
    layout = layout_for_seed(make_config("c3", layout_seed=3))
    for cls, count in enumerate((6, 5, 5)):
        island = island_layout(layout, cls)
        slots = np.flatnonzero(layout.agent_classes == cls)
        assert island.agent_classes.tolist() == [cls] * count
        assert np.array_equal(island.agent_starts, layout.agent_starts[slots])
        assert np.array_equal(island.ore_positions, layout.ore_positions)
