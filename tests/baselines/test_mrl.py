"""MRL (spec 4.3): seeded bit-identity, every engine step counted, the agents' islands from mu (at least one per
class), the mixed reward, the mu update on the island fitnesses, the best island's team, bad configs."""

import numpy as np
import pandas as pd
import pytest
import torch

from baselines import allocation
from moiim import composition
from baselines.mrl import MRLConfig, MRLLearner
from baselines.policy_gradient import AgentVecEnv, actor_vector
from moiim.run.loop import train
from mining_env.config import fitness_bounds
from moiim.evaluation import TeamEvaluator
from moiim.run.storage import load_checkpoint

SCORING = (("coupling", 1), ("presence_only", True))
T = 50


def tiny(**changes):
    return MRLConfig(**{"rollout_episodes": 2, "ppo_epochs": 1, "ppo_minibatches": 1, "init_scale": 10.0,
                        "env_overrides": SCORING, "checkpoint_every": 1, "total_frames": 3 * 450, **changes})


def comparable(metrics: pd.DataFrame) -> pd.DataFrame:
    return metrics.drop(columns=["wall_seconds"])


def test_same_seed_same_run_bit_for_bit_and_another_seed_differs(tmp_path):
    a = train(MRLLearner, tiny(), tmp_path / "a", progress=False)
    b = train(MRLLearner, tiny(), tmp_path / "b", progress=False)
    pd.testing.assert_frame_equal(comparable(a), comparable(b))
    assert len(a) == 3 and a["best_refined_fraction"].max() > 0
    sa, sb = (load_checkpoint(tmp_path / run / "checkpoint.pt")["learner"] for run in "ab")
    for ma, mb in zip(sum(sa["models"], []), sum(sb["models"], [])):
        assert all(torch.equal(ma["policy"][k], mb["policy"][k]) for k in ma["policy"])
        assert torch.equal(ma["optimizer"]["state"][0]["exp_avg"], mb["optimizer"]["state"][0]["exp_avg"])
    c = train(MRLLearner, tiny(seed=1), tmp_path / "c", progress=False)
    assert not comparable(c).equals(comparable(a))


def test_frames_are_every_engine_step_of_the_islands_and_the_report(engine_steps):
    counted = engine_steps
    learner = MRLLearner(tiny(rollout_episodes=3))
    learner.start()
    assert learner.frames == counted["frames"] == 3 * 3 * T + 3 * T  # 3 islands x 3 episodes, 3 island teams
    learner.step()
    assert learner.frames == counted["frames"] == 2 * (3 * 3 * T + 3 * T)


def test_agents_pick_islands_from_mu_and_every_class_plays_on_every_island(monkeypatch):
    calls = []

    def allocate(mu, n, rng):  # record the draws' mu; send every agent to island 0
        calls.append((np.array(mu), n))
        return np.zeros(n, dtype=np.int64)

    monkeypatch.setattr(allocation, "allocate", allocate)
    learner = MRLLearner(tiny())
    learner.w[1] = [0.5, 0.0, -0.5]
    learner.start()
    assert [n for _, n in calls] == [18, 15, 15]  # the preset's (6, 5, 5) agents, times three islands
    np.testing.assert_array_equal(calls[1][0], composition.softmax(np.array([0.5, 0.0, -0.5])))
    assert learner.landed.tolist() == [[18, 1, 1], [15, 1, 1], [15, 1, 1]]  # one of each class where none landed
    for c in range(3):
        own = learner.layout.agent_starts[learner.classes == c]
        assert np.array_equal(learner.roster[c]["starts"][:len(own)], own)  # the layout's own slots come first
        assert len(learner.roster[c]["starts"]) == 3 * len(own)


def test_the_reward_mixes_normalised_fitness_and_utility():
    learner = MRLLearner(tiny(fitness_weight=0.4, utility_weight=2.0, objective_weights=(0.25, 0.75)))
    bounds = fitness_bounds(learner.layout, learner.env)
    team_reward = torch.tensor([[bounds[0] * 0.5, bounds[1] * 0.2], [0.0, 0.0]], dtype=torch.float32)
    utility = torch.tensor([[1.0, 3.0], [0.0, 2.0]])
    reward = learner._reward(None, team_reward, utility)
    expected = torch.tensor([[0.4 * (0.25 * 0.5 + 0.75 * 0.2) + 2.0, 0.4 * 0.275 + 6.0], [0.0, 4.0]])
    torch.testing.assert_close(reward, expected)


def test_each_class_s_mu_follows_its_mean_return_on_each_island_and_every_policy_learns(monkeypatch):
    returns = {}  # each island rollout's VecEnv: its sub-envs' rewards summed
    step_wait = AgentVecEnv.step_wait

    def recording(self):
        out = step_wait(self)
        returns.setdefault(self, np.zeros(self.num_envs))[:] += out[1]
        return out

    monkeypatch.setattr(AgentVecEnv, "step_wait", recording)
    learner = MRLLearner(tiny(mu_learning_rate=1e-2))
    learner.start()
    before = [[actor_vector(m.policy) for m in per_class] for per_class in learner.models]
    w = learner.w.copy()
    learner.step()
    assert len(returns) == 2 * 3  # one rollout per island per step
    for i, (venv, total) in enumerate(list(returns.items())[3:]):
        classes = np.tile(venv.engine.agent_classes[0].numpy(), 2)
        for c in range(3):
            assert learner.island_fitness[c, i] == pytest.approx(total[classes == c].mean(), rel=1e-6)
    for c in range(3):
        np.testing.assert_array_equal(learner.w[c], composition.update_weights(w[c], learner.island_fitness[c], 1e-2, 0.01))
        for i in range(3):
            assert not torch.equal(actor_vector(learner.models[c][i].policy), before[c][i])  # PPO moved it


def test_the_best_island_s_team_is_reported_and_its_weights_replay(tmp_path):
    metrics = train(MRLLearner, tiny(total_frames=2 * 450), tmp_path, progress=False)
    islands = metrics[[f"refined_fraction_island{i}" for i in range(3)]].to_numpy()
    assert np.array_equal(metrics["best_refined_fraction"].to_numpy(), islands.max(axis=1))
    assert np.array_equal(metrics["best_island"].to_numpy(), islands.argmax(axis=1))
    learner = MRLLearner(tiny())
    learner.load_state_dict(load_checkpoint(tmp_path / "checkpoint.pt")["learner"])
    vectors = learner._island_teams()
    for i in range(3):  # island i's team: its class-c policy in every class-c slot of the preset's composition
        for s, c in enumerate(learner.classes):
            assert torch.equal(vectors[i * 16 + s], actor_vector(learner.models[c][i].policy))
    front = pd.read_csv(tmp_path / "pareto_front.csv")
    teams = torch.load(tmp_path / "pareto_teams.pt", weights_only=True)
    replay = TeamEvaluator(learner.env, learner.layout).evaluate(teams["classes"].numpy(),
                                                               teams["vectors"].reshape(len(front) * 16, -1))
    assert np.array_equal(replay.phi, front[["phi0", "phi1"]].to_numpy())


@pytest.mark.parametrize("field, value, words", [
    ("n_islands", 0, "integer >= 1"), ("fitness_weight", -0.5, ">= 0"), ("utility_weight", float("nan"), "finite"),
    ("objective_weights", (1.0,), "two finite weights"), ("objective_weights", (1.0, -1.0), "two finite weights"),
    ("init_scale", 0, "> 0"), ("mu_learning_rate", -1, ">= 0"), ("ppo_epochs", 0, ">= 1"),
    ("seed", -1, "integer >= 0")])
def test_bad_config_values_are_clear_errors(field, value, words):
    with pytest.raises(ValueError, match=rf"MRLConfig\.{field}=.*{words}"):
        MRLConfig(**{field: value})
