"""moiim.archives: the elite archive's replace-by-elites and append rules, the novelty archive's append-only
rule, re-projection, and the k-nearest-neighbour novelty."""

import numpy as np
import pytest
import torch

from moiim.archives import EliteArchive, NoveltyArchive
from moiim.run.storage import load_checkpoint, save_checkpoint
from moiim.teams import Teams


def describe(ids):
    """A stand-in encoder: policy ``i`` sits at ``(i, -2i)``."""
    ids = np.asarray(ids, dtype=float)
    return np.stack([ids, -2 * ids], axis=1)


def shifted(ids):
    return describe(ids) + 100.0


# rovers 1, 2, 3; excavator 7; refiners 8, 9. Rover 2 sits in teams 0 and 1, rover 1 twice in team 0.
ELITES = Teams([[1, 1, 2, 7, 8], [2, 3, 7, 9, 9]], [[0, 0, 0, 1, 2], [0, 0, 1, 2, 2]])
PHI = np.array([[4.0, 0.0], [0.0, 2.0]])
FRONT = np.array([True, False])


def test_refresh_known_answer():
    archive = EliteArchive(0, latent_dim=2)
    archive.refresh(ELITES, PHI, FRONT, describe)
    assert archive.ids.tolist() == [1, 2, 3]
    assert archive.n_teams.tolist() == [1, 2, 1]  # rover 1 counts team 0 once, though it holds two slots
    np.testing.assert_array_equal(archive.mean_fitness, [[4, 0], [2, 1], [0, 2]])
    np.testing.assert_array_equal(archive.mean_deviation([1.0, 1.0]), [[3, 1], [2, 1], [1, 1]])
    assert archive.on_front.tolist() == [True, True, False]
    np.testing.assert_array_equal(archive.descriptors, describe([1, 2, 3]))
    refiners = EliteArchive(2, latent_dim=2)
    refiners.refresh(ELITES, PHI, FRONT, describe)
    assert refiners.ids.tolist() == [8, 9] and refiners.n_teams.tolist() == [1, 1]


def test_refresh_replaces_the_content_and_add_appends_products():
    archive = EliteArchive(0, latent_dim=2)
    archive.refresh(ELITES, PHI, FRONT, describe)
    assert archive.add([5, 2, 5, 4], describe).tolist() == [5, 4]  # 2 is present; 5 once
    assert archive.ids.tolist() == [1, 2, 3, 5, 4]
    assert archive.n_teams.tolist() == [1, 2, 1, 0, 0]
    assert np.isnan(archive.mean_fitness[3:]).all() and not archive.on_front[3:].any()
    np.testing.assert_array_equal(archive.descriptors, describe([1, 2, 3, 5, 4]))
    # the next mainland phase's elites: only rover 3 and 5 are still in an elite team
    archive.refresh(Teams([[3, 5, 7]], [[0, 0, 1]]), np.array([[1.0, 1.0]]), np.array([True]), describe)
    assert archive.ids.tolist() == [3, 5]
    np.testing.assert_array_equal(archive.mean_fitness, [[1, 1], [1, 1]])
    assert archive.on_front.tolist() == [True, True]


def test_reproject_redescribes_every_member():
    archive = EliteArchive(0, latent_dim=2)
    archive.refresh(ELITES, PHI, FRONT, describe)
    archive.add([6], describe)
    archive.reproject(shifted)
    np.testing.assert_array_equal(archive.descriptors, shifted([1, 2, 3, 6]))
    novelty = NoveltyArchive(latent_dim=2)
    novelty.add([4, 1], describe)
    novelty.reproject(lambda ids: torch.as_tensor(shifted(ids)))  # tensors are accepted
    np.testing.assert_array_equal(novelty.descriptors, shifted([4, 1]))


def test_novelty_archive_is_append_only_and_grows():
    archive = NoveltyArchive(latent_dim=2)
    assert archive.add([3, 1, 3], describe).tolist() == [3, 1]
    assert archive.add([1, 2], describe).tolist() == [2]
    assert archive.ids.tolist() == [3, 1, 2] and 2 in archive and 7 not in archive
    many = np.arange(10, 510)
    archive.add(many, describe)
    assert len(archive) == 503
    np.testing.assert_array_equal(archive.descriptors, describe(np.concatenate([[3, 1, 2], many])))


def test_novelty_known_answer_and_k_larger_than_the_archive():
    archive = NoveltyArchive(latent_dim=2)
    archive.add([0, 1, 2], lambda ids: np.array([[0.0, 0.0], [3.0, 4.0], [0.0, 1.0]]))
    queries = np.array([[0.0, 0.0], [0.0, 4.0]])
    np.testing.assert_allclose(archive.novelty(queries, k=1), [0.0, 3.0])
    np.testing.assert_allclose(archive.novelty(queries, k=2), [0.5, 3.0])  # (0 + 1) / 2, (3 + 3) / 2
    np.testing.assert_allclose(archive.novelty(queries, k=10), [(0 + 5 + 1) / 3, (4 + 3 + 3) / 3])
    np.testing.assert_array_equal(archive.descriptors_without(1), [[0.0, 0.0], [0.0, 1.0]])
    np.testing.assert_array_equal(archive.descriptors_without(9), archive.descriptors)  # not a member: all


def test_novelty_matches_brute_force_on_random_points():
    rng = np.random.default_rng(0)
    points = rng.normal(size=(700, 3))
    archive = NoveltyArchive(latent_dim=3)
    archive.add(np.arange(700), lambda ids: points[ids])
    queries = rng.normal(size=(40, 3))
    d = np.linalg.norm(queries[:, None] - points[None], axis=-1)
    np.testing.assert_allclose(archive.novelty(torch.as_tensor(queries), k=10), np.sort(d, axis=1)[:, :10].mean(1))


def test_bad_inputs_raise():
    archive = NoveltyArchive(latent_dim=2)
    with pytest.raises(ValueError, match="empty"):
        archive.novelty(np.zeros((1, 2)))
    with pytest.raises(ValueError, match="shape"):
        archive.add([1, 2], lambda ids: np.zeros((2, 3)))
    assert len(archive) == 0  # nothing inserted by the failed add
    with pytest.raises(ValueError, match="NaN"):
        archive.add([1], lambda ids: np.full((1, 2), np.nan))
    archive.add([1], describe)
    with pytest.raises(ValueError, match="must be"):
        archive.novelty(np.zeros((1, 3)))
    with pytest.raises(ValueError, match="k="):
        archive.novelty(np.zeros((1, 2)), k=0)
    with pytest.raises(ValueError, match="cls"):
        EliteArchive(3, latent_dim=2)
    with pytest.raises(ValueError, match="latent_dim"):
        NoveltyArchive(latent_dim=0)
    with pytest.raises(ValueError, match="one row per team"):
        EliteArchive(0, 2).refresh(ELITES, PHI[:1], FRONT, describe)


def test_state_dicts_round_trip_through_a_weights_only_checkpoint(tmp_path):
    elite = EliteArchive(0, latent_dim=2)
    elite.refresh(ELITES, PHI, FRONT, describe)
    elite.add([6], describe)
    novelty = NoveltyArchive(latent_dim=2)
    novelty.add([5, 3, 9], describe)
    save_checkpoint(tmp_path / "a.pt", {"elite": elite.state_dict(), "novelty": novelty.state_dict()})
    state = load_checkpoint(tmp_path / "a.pt")
    e2, n2 = EliteArchive.from_state_dict(state["elite"]), NoveltyArchive.from_state_dict(state["novelty"])
    for name in ("ids", "descriptors", "n_teams", "on_front", "mean_fitness"):
        np.testing.assert_array_equal(getattr(e2, name), getattr(elite, name))
    np.testing.assert_array_equal(n2.ids, novelty.ids)
    np.testing.assert_array_equal(n2.descriptors, novelty.descriptors)
