"""MO-AIM (spec 4.2): seeded bit-identity, every engine step counted, the islands' PPO products, the mu update
over the mainlands against its utilities, migration by the allocation, bad configs."""

import numpy as np
import pandas as pd
import pytest
import torch

from baselines import allocation
from moiim import composition
from baselines.moaim import MOAIMConfig, MOAIMLearner
from baselines.policy_gradient import actor_vector
from moiim.run.loop import train
from moiim.evaluation import TeamEvaluator
from moiim.run.storage import load_checkpoint

SCORING = (("coupling", 1), ("presence_only", True))
T = 50


def tiny(**changes):
    return MOAIMConfig(**{"population_size": 4, "n_elites": 1, "island_population": 3, "rollout_episodes": 2,
                          "ppo_epochs": 1, "ppo_minibatches": 1, "migration_period": 2, "init_scale": 10.0,
                          "env_overrides": SCORING, "checkpoint_every": 1, "total_frames": 2600, **changes})


def comparable(metrics: pd.DataFrame) -> pd.DataFrame:
    return metrics.drop(columns=["wall_seconds"])


def test_same_seed_same_run_bit_for_bit_and_another_seed_differs(tmp_path):
    a = train(MOAIMLearner, tiny(), tmp_path / "a", progress=False)
    b = train(MOAIMLearner, tiny(), tmp_path / "b", progress=False)
    pd.testing.assert_frame_equal(comparable(a), comparable(b))
    assert len(a) == 2 and a["best_refined_fraction"].max() > 0  # generation 2 ends a period
    sa, sb = (load_checkpoint(tmp_path / run / "checkpoint.pt")["learner"] for run in "ab")
    assert torch.equal(sa["registry"]["storage"], sb["registry"]["storage"])
    for ia, ib in zip(sa["islands"], sb["islands"]):
        assert torch.equal(ia["ids"], ib["ids"]) and torch.equal(ia["dataset"], ib["dataset"])
        assert all(torch.equal(ia["policy"][k], ib["policy"][k]) for k in ia["policy"])
    assert (tmp_path / "a" / "pareto_front.csv").read_bytes() == (tmp_path / "b" / "pareto_front.csv").read_bytes()
    c = train(MOAIMLearner, tiny(seed=1), tmp_path / "c", progress=False)
    assert not comparable(c).equals(comparable(a))


def test_frames_are_every_engine_step_of_mainlands_ppo_rollouts_and_descriptions(engine_steps):
    counted = engine_steps
    config = tiny()
    learner = MOAIMLearner(config)
    learner.start()
    # initial populations described, then generation 1: mainlands, one PPO rollout and one description per island
    per_generation = 3 * 4 * T + 3 * (2 * T + T)
    assert learner.frames == counted["frames"] == 3 * 3 * T + per_generation
    learner.step()  # generation 2 ends a period: the elites' new policies are described on their islands
    assert learner.frames == counted["frames"] > 3 * 3 * T + 2 * per_generation
    learner.step()
    assert learner.frames == counted["frames"]


def test_an_island_iteration_is_a_perturbed_actor_improved_by_ppo(monkeypatch):
    learner = MOAIMLearner(tiny())
    learner.start()
    lineage = learner.registry.lineage()
    for island in learner.islands:
        assert len(island.ids) == 4 and island.iterations == 1  # 3 random actors and one product
        product = int(island.ids[-1])
        parent, = learner.registry.parents(product)
        assert parent in island.ids[:3].tolist() and learner.registry.origin(parent) == "init"
        row = lineage[lineage["id"] == product].iloc[0]
        assert row["origin"] == "mutation+ppo" and row["parents"] == str(parent)
        vector = learner.registry.vectors([product])[0]
        assert torch.equal(vector, actor_vector(island.model.policy))  # PPO's actor, as a moiim.policy vector
        assert not torch.equal(vector, learner.registry.vectors([parent])[0])
        assert island.descriptors.shape == (4, 2 * T) and len(island.dataset) == 4


def test_each_island_s_mu_over_the_mainlands_follows_the_utility_summed_on_each(monkeypatch):
    utilities, updates = [], []
    evaluate, update = TeamEvaluator.evaluate, composition.update_weights

    def recording_evaluate(self, classes, vectors, record=False):
        out = evaluate(self, classes, vectors, record)
        if record:
            utilities.append((classes, out.rollout.utility.double().sum(dim=1).numpy()))
        return out

    def recording_update(w, f, alpha, nu):
        updates.append((np.array(w), np.array(f)))
        return update(w, f, alpha, nu)

    monkeypatch.setattr(TeamEvaluator, "evaluate", recording_evaluate)
    monkeypatch.setattr(composition, "update_weights", recording_update)
    learner = MOAIMLearner(tiny(mu_learning_rate=1e-3))
    learner.start()
    learner.step()  # generation 2: the period's end
    assert len(utilities) == 2 and len(updates) == 3
    expected = np.zeros((3, 3))
    for classes, per_agent in utilities:  # (3 mainlands * 4 teams, S)
        for c in range(3):
            expected[c] += (per_agent * (classes == c)).reshape(3, 4, -1).sum(axis=(1, 2))
    for c, (w, f) in enumerate(updates):
        assert np.array_equal(w, np.zeros(3))
        np.testing.assert_allclose(f, expected[c], rtol=1e-12)
        np.testing.assert_allclose(learner.w[c], update(np.zeros(3), expected[c], 1e-3, 0.01), rtol=1e-12)
    assert np.array_equal(learner.period_utility, np.zeros((3, 3)))  # a new period


def test_migration_draws_each_mainland_s_new_teams_from_the_actors_allocated_to_it(monkeypatch):
    def allocate(mu, n, rng):  # every actor to mainland 0 but the last, to mainland 1; none to mainland 2
        return np.array([0] * (n - 1) + [1])

    monkeypatch.setattr(allocation, "allocate", allocate)
    learner = MOAIMLearner(tiny(population_size=6, n_elites=2))
    learner.start()
    learner.step()
    assert len(learner.islands[0].ids) <= learner.config.archive_capacity
    for c, island in enumerate(learner.islands):
        assert np.all(np.diff(island.utility) <= 0)  # the archive, best first
        for m, teams in enumerate(learner.teams):
            new = teams[2:]
            ids = new.ids[new.classes == c]
            pool = {0: island.ids[:-1], 1: island.ids[-1:], 2: island.ids}[m]
            assert set(ids.tolist()) <= set(pool.tolist()), (c, m)
        assert set(learner.teams[1][2:].ids[learner.teams[1][2:].classes == c].tolist()) == {int(island.ids[-1])}


@pytest.mark.parametrize("field, value, words", [
    ("n_mainlands", 0, "integer >= 1"), ("population_size", 1, "integer >= 2"), ("n_elites", 20, "fewer than"),
    ("island_population", 0, ">= 1"), ("ppo_rollouts", 0, ">= 1"), ("migration_period", 0, ">= 1"),
    ("archive_capacity", 0, ">= 1"), ("archive_threshold", -1, ">= 0"), ("mutation_prob", 1.5, r"\[0, 1\]"),
    ("crossover", "two-point", "expected one of"), ("init_scale", 0, "> 0"), ("mu_entropy", float("inf"), "finite"),
    ("rollout_episodes", 0, ">= 1"), ("env_preset", "c9", "expected one of")])
def test_bad_config_values_are_clear_errors(field, value, words):
    with pytest.raises(ValueError, match=rf"MOAIMConfig\.{field}=.*{words}"):
        MOAIMConfig(**{field: value})
