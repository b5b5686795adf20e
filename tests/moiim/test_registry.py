"""moiim.registry: ids, exact weight storage, lineage rules and export, release and checkpoints."""

import numpy as np
import pandas as pd
import pytest
import torch

from moiim.registry import PolicyRegistry
from moiim.run.storage import load_checkpoint, save_checkpoint
from moiim.teams import Teams

D = 7


def _vectors(n, seed=0):
    return torch.randn(n, D, generator=torch.Generator().manual_seed(seed))


def _small_tree():
    """0, 1 init rovers; 2 = crossover(0, 1); 3 = mutation(2); 4 = es(3); 5 ddpg refiner without parent."""
    reg = PolicyRegistry(D, capacity=2)
    v = _vectors(6)
    reg.add(v[:2], 0, "init", 0)
    reg.add(v[2], 0, "crossover", 1, [(0, 1)])
    reg.add(v[3], 0, "mutation", 2, [(2,)])
    reg.add(v[4], 0, "es", 2, [(3,)])
    reg.add(v[5], 2, "ddpg", 3)
    return reg, v


def test_ids_are_consecutive_and_weights_round_trip_exactly_past_the_initial_capacity():
    reg, v = _small_tree()
    assert len(reg) == 6
    assert torch.equal(reg.vectors([5, 0, 3]), v[[5, 0, 3]])
    assert reg.classes([0, 5]).tolist() == [0, 2]
    assert reg.add(_vectors(3, seed=1), [1, 2, 1], "init", 4).tolist() == [6, 7, 8]
    assert torch.equal(reg.vectors(np.arange(6)), v)


def test_one_batch_of_mixed_origins_is_what_one_by_one_registration_gives():
    reg, v = _small_tree()
    one_by_one, _ = _small_tree()
    children = [(1, "crossover", (0, 1)), (0, "mutation", (2,)), (1, "crossover+mutation", (3, 4))]
    ids = reg.add(v[:3], [c for c, _, _ in children], [o for _, o, _ in children], 5, [p for _, _, p in children])
    for vector, (cls, origin, parents) in zip(v[:3], children):
        one_by_one.add(vector, cls, origin, 5, [parents])
    assert ids.tolist() == [6, 7, 8]
    assert reg.lineage().equals(one_by_one.lineage())
    assert all(torch.equal(x, y) for x, y in zip(reg.state_dict().values(), one_by_one.state_dict().values())
               if isinstance(x, torch.Tensor))
    with pytest.raises(ValueError, match="origin has 1 entries; expected 2"):
        reg.add(v[:2], 0, ["init"], 5)


def test_vectors_are_copies():
    reg, v = _small_tree()
    reg.vectors([0])[0].fill_(99.0)
    assert torch.equal(reg.vectors([0])[0], v[0])


def test_records_and_lineage_known_answer(tmp_path):
    reg, _ = _small_tree()
    assert reg.origin(2) == "crossover" and reg.parents(2) == (0, 1) and reg.generation(2) == 1
    assert reg.edges().tolist() == [[0, 2], [1, 2], [2, 3], [3, 4]]
    path = tmp_path / "lineage.csv"
    reg.write_lineage(path)
    table = pd.read_csv(path, keep_default_na=False)
    assert table["id"].tolist() == list(range(6))
    assert table["origin"].tolist() == ["init", "init", "crossover", "mutation", "es", "ddpg"]
    assert table["class_name"].tolist() == ["rover"] * 5 + ["refiner"]
    assert table["generation"].tolist() == [0, 0, 1, 2, 2, 3]
    assert [str(p) for p in table["parents"]] == ["", "", "0;1", "2", "3", ""]
    assert table["n_teams"].tolist() == [0] * 6 and (table["mean_phi_0"] == "").all()  # nobody played yet


def test_evaluations_are_counted_once_per_team_with_the_mean_team_fitness(tmp_path):
    reg, _ = _small_tree()
    teams = Teams([[0, 0, 5], [0, 2, 5]], [[0, 0, 2], [0, 0, 2]])  # policy 0 holds two slots of team 0
    reg.record_evaluations(teams, np.array([[4.0, 1.0], [2.0, 0.0]]))
    reg.record_evaluations(teams[1], np.array([[0.0, 2.0]]))
    assert reg.n_teams([0, 1, 2, 5]).tolist() == [3, 0, 2, 3]
    table = reg.lineage()
    np.testing.assert_allclose(table.loc[[0, 2, 5], ["mean_phi_0", "mean_phi_1"]], [[2, 1], [1, 1], [2, 1]])
    assert table.loc[[1, 3, 4], "mean_phi_0"].isna().all()
    with pytest.raises(ValueError, match="one row per team"):
        reg.record_evaluations(teams, np.zeros((1, 2)))
    with pytest.raises(ValueError, match="not registered"):
        reg.record_evaluations(Teams([[9]], [[0]]), np.zeros((1, 2)))


@pytest.mark.parametrize("kwargs, match", [
    (dict(origin="copy"), "origin"),
    (dict(origin="crossover", parents=[(0,)]), "parents"),
    (dict(origin="mutation", parents=[(9,)]), "registered"),
    (dict(origin="init", parents=[(0,)]), "parents"),
    (dict(origin="es"), "parents"),
    (dict(origin=["init", "copy"], vectors=_vectors(2)), "origin='copy'"),
    (dict(classes=3), "classes"),
    (dict(generation=-1), "generation"),
])
def test_bad_registrations_raise_naming_the_problem(kwargs, match):
    reg, _ = _small_tree()
    args = dict(vectors=_vectors(1), classes=0, origin="init", generation=0, parents=None) | kwargs
    with pytest.raises(ValueError, match=match):
        reg.add(**args)
    assert len(reg) == 6  # nothing half-registered


def test_bad_vectors_raise():
    reg = PolicyRegistry(D)
    with pytest.raises(ValueError, match="shape"):
        reg.add(torch.zeros(2, D + 1), 0, "init", 0)
    with pytest.raises(ValueError, match="NaN"):
        reg.add(torch.full((D,), float("nan")), 0, "init", 0)
    with pytest.raises(ValueError, match="not registered"):
        reg.vectors([0])
    with pytest.raises(ValueError, match="dim"):
        PolicyRegistry(0)


def test_release_frees_the_row_for_reuse_and_keeps_the_lineage():
    reg, v = _small_tree()
    rows_before = reg.state_dict()["storage"].shape[0]
    reg.release([1])
    assert reg.has_weights([0, 1, 2]).tolist() == [True, False, True]
    with pytest.raises(ValueError, match="released"):
        reg.vectors([1])
    with pytest.raises(ValueError, match="already released"):
        reg.release([1])
    new = _vectors(1, seed=5)
    (pid,) = reg.add(new, 0, "mutation", 4, [(1,)])  # a released policy can still be named as a parent
    assert reg.state_dict()["storage"].shape[0] == rows_before  # the freed row was reused
    assert torch.equal(reg.vectors([pid, 0, 2]), torch.cat([new, v[[0, 2]]]))
    assert reg.lineage()["parents"].tolist()[pid] == "1"


def test_state_dict_round_trips_through_a_weights_only_checkpoint(tmp_path):
    reg, _ = _small_tree()
    reg.release([4])
    reg.record_evaluations(Teams([[0, 2, 5]], [[0, 0, 2]]), np.array([[1.5, 0.5]]))
    save_checkpoint(tmp_path / "reg.pt", {"registry": reg.state_dict()})
    back = PolicyRegistry.from_state_dict(load_checkpoint(tmp_path / "reg.pt")["registry"])
    pd.testing.assert_frame_equal(back.lineage(), reg.lineage())
    assert torch.equal(back.vectors([0, 1, 2, 3, 5]), reg.vectors([0, 1, 2, 3, 5]))
    assert not back.has_weights([4])[0]
    # the two registries continue identically
    a = reg.add(_vectors(3, seed=2), 1, "init", 5)
    b = back.add(_vectors(3, seed=2), 1, "init", 5)
    assert a.tolist() == b.tolist()
    assert torch.equal(reg.vectors(a), back.vectors(b))
    assert reg.state_dict()["row"].tolist() == back.state_dict()["row"].tolist()


def test_island_lineage_follows_every_parent_and_is_rebuilt_after_a_checkpoint(tmp_path):
    reg, v = _small_tree()  # 4 = es(3); 5 = ddpg
    reg.add(v[0], 0, "mutation", 4, [(4,)])             # 6: a child of an ES product
    reg.add(v[1], 0, "crossover", 4, [(0, 6)])          # 7: its second parent descends from an island
    reg.add(v[1], 0, "crossover", 4, [(0, 3)])          # 8: neither parent does
    expected = [False, False, False, False, True, True, True, True, False]
    assert reg.island_lineage(np.arange(9)).tolist() == expected
    assert reg.origins([4, 5, 8]).tolist() == ["es", "ddpg", "crossover"]
    save_checkpoint(tmp_path / "r.pt", reg.state_dict())
    restored = PolicyRegistry.from_state_dict(load_checkpoint(tmp_path / "r.pt"))
    assert restored.island_lineage(np.arange(9)).tolist() == expected


def test_release_all_except_frees_every_other_policy_with_weights_also_after_a_checkpoint(tmp_path):
    reg, v = _small_tree()
    reg.release([1])
    reg.release_all_except({0, 4})
    assert reg.has_weights(np.arange(6)).tolist() == [True, False, False, False, True, False]
    save_checkpoint(tmp_path / "r.pt", reg.state_dict())
    restored = PolicyRegistry.from_state_dict(load_checkpoint(tmp_path / "r.pt"))
    new = restored.add(_vectors(1, seed=3), 0, "init", 5)
    restored.release_all_except({int(new[0])})
    assert restored.has_weights(np.arange(7)).tolist() == [False] * 6 + [True]
