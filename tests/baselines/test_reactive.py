"""baselines.reactive: the greedy-reactive policy reads the 20 sensors as documented, gives valid deterministic
actions through the engine, and refines ores on the easiest rung (spec 4.4); the heading search finds the
heading, and the two convoys, that explicit layouts need."""

import math

import pytest
import torch

from baselines.reactive import (GreedyReactivePolicy, best_heading_search, convoy_of_agents, convoys_affordable,
                                reactive_score)
from mining_env.config import OBS_DIM, Layout, layout_for_seed, make_config
from mining_env.engine import BatchedMiningEngine, rollout

ROVER, EXCAVATOR, REFINER = 0, 1, 2


def _obs(**sensors):
    """One agent's observation with the given ``{index: value}`` sensors, as a ``(1, 1, 20)`` batch."""
    obs = torch.zeros(1, 1, OBS_DIM)
    for index, value in sensors.items():
        obs[0, 0, int(index[1:])] = value
    return obs


@pytest.mark.parametrize("cls, sensors, move", [
    (ROVER, {"s13": 0.2}, (-1.0, 1.0)),                   # iron in quadrant 1 (-x, +y): full speed there
    (ROVER, {"s19": 0.1, "s12": 0.05}, (1.0, -1.0)),      # calcite in quadrant 3 is the densest
    (ROVER, {"s14": 4.0}, (-0.25, -0.25)),                # settles: density 4 > 1, a quarter of full speed
    (ROVER, {"s5": 0.5}, (1.0, 0.0)),                     # only an excavator in sight: rovers explore
    (EXCAVATOR, {"s2": 0.3, "s12": 0.5}, (-1.0, -1.0)),   # a rover in sight: follow it, ahead of the ore
    (REFINER, {"s7": 2.0}, (0.25, -0.25)),                # close behind its excavator: slows to 0.5 / 2
    (REFINER, {"s1": 0.3}, (1.0, 0.0)),                   # rovers are not its leader: explore
])
def test_known_readings_give_known_moves(cls, sensors, move):
    action = GreedyReactivePolicy(torch.tensor([cls]))(_obs(**sensors))[0, 0]
    assert action.tolist() == pytest.approx([*move, 1.0])


def test_actions_through_the_engine_are_valid_and_deterministic():
    config = make_config("c3", layout_seed=4)
    engine = BatchedMiningEngine(config, layout_for_seed(config), batch_size=2, dtype=torch.float64)
    policy = GreedyReactivePolicy(engine.agent_classes)
    first, second = rollout(engine, policy, record=True), rollout(engine, policy, record=True)
    assert first.actions.shape == (2, config.max_steps, 16, 3)
    assert first.actions.abs().max() <= 1.0 and (first.actions[..., 2] == 1.0).all()
    assert torch.equal(first.actions, second.actions) and torch.equal(first.actions[0], first.actions[1])


def test_it_refines_ores_on_the_easiest_rung():
    scores = [reactive_score(config, layout_for_seed(config))
              for config in (make_config("c1", layout_seed=seed) for seed in range(5))]
    assert max(scores) > 0


def test_per_episode_headings_and_settle_densities_play_as_that_episodes_own_policy():
    config = make_config("c3", layout_seed=1)
    engine = BatchedMiningEngine(config, layout_for_seed(config), batch_size=2, dtype=torch.float64)
    settings = [((0.6, -1.0), 0.5), ((-1.0, 0.2), 2.0)]
    per_episode = dict(explore_heading=torch.tensor([[h] for h, _ in settings], dtype=torch.float64),
                       settle_density=torch.tensor([[d] for _, d in settings], dtype=torch.float64))
    both = GreedyReactivePolicy(engine.agent_classes, **per_episode)
    together = rollout(engine, both, record=True).actions
    for episode, (heading, settle) in enumerate(settings):
        alone = rollout(engine, GreedyReactivePolicy(engine.agent_classes, heading, settle), record=True).actions
        assert torch.equal(together[episode], alone[episode])


def _one_of_each_class_per_convoy(ores, starts):
    """Agents ``(rover, excavator, refiner)`` per start in ``starts``, ores of value 5 and radius 6."""
    return Layout(ore_positions=ores, ore_types=[0] * len(ores), ore_values=[5.0] * len(ores),
                  ore_radii=[6.0] * len(ores), agent_classes=[0, 1, 2] * len(starts),
                  agent_starts=[start for start in starts for _ in range(3)], obs_radii=[12.0] * 3 * len(starts))


def test_the_search_finds_the_heading_toward_an_ore_out_of_sight():
    config = make_config("c1")
    layout = _one_of_each_class_per_convoy([(15.0, 50.0)], [(50.0, 50.0)])  # 35 units west, sensed from 12
    assert reactive_score(config, layout) == 0  # the default heading, east, never meets it
    found = best_heading_search(config, layout)
    assert found.refined_fraction == 1.0 and math.cos(found.headings[0]) < 0
    assert reactive_score(config, layout, explore_heading=(math.cos(found.headings[0]), math.sin(found.headings[0])),
                          settle_density=found.settle_density) == 1.0  # what the batch found, played alone


def test_two_convoys_refine_the_ores_on_opposite_sides_that_one_convoy_cannot():
    # A memoryless convoy that senses nothing goes straight on: having refined one ore, it never turns back.
    config = make_config("c1")
    layout = _one_of_each_class_per_convoy([(10.0, 50.0), (90.0, 50.0)], [(45.0, 50.0), (55.0, 50.0)])
    assert convoys_affordable(layout.config_for(config)) == 2
    assert best_heading_search(config, layout, convoys=1).refined_fraction == 0.5
    two = best_heading_search(config, layout, convoys=2)
    assert two.refined_fraction == 1.0 and math.cos(two.headings[0]) * math.cos(two.headings[1]) < 0


def test_the_rungs_afford_two_convoys_at_coupling_one_only():
    assert [convoys_affordable(make_config(rung)) for rung in ("c1", "c2", "c3", "c4")] == [2, 1, 1, 1]


@pytest.mark.parametrize("options, match", [
    (dict(agent_classes=torch.tensor([0, 3])), "agent_classes"),
    (dict(agent_classes=torch.tensor([0]), explore_heading=(0.0, 0.0)), "explore_heading"),
    (dict(agent_classes=torch.tensor([0]), explore_heading="east"), "explore_heading"),
    (dict(agent_classes=torch.tensor([0]), explore_heading=torch.tensor([[1.0, 0.0], [0.0, 0.0]])),
     "explore_heading"),
    (dict(agent_classes=torch.tensor([0]), settle_density=0.0), "settle_density"),
    (dict(agent_classes=torch.tensor([0]), settle_density=torch.tensor([1.0, -1.0])), "settle_density"),
    (dict(agent_classes=torch.tensor([0]), settle_density=True), "settle_density"),
    (dict(agent_classes=torch.tensor([0]), follow_density=float("inf")), "follow_density"),
])
def test_bad_options_raise(options, match):
    with pytest.raises(ValueError, match=match):
        GreedyReactivePolicy(**options)


@pytest.mark.parametrize("options, match", [
    (dict(convoys=0), "convoys"), (dict(n_headings=2.5), "n_headings"), (dict(settle_densities=()), "settle"),
])
def test_bad_search_options_raise(options, match):
    config = make_config("c1", layout_seed=0)
    with pytest.raises(ValueError, match=match):
        best_heading_search(config, layout_for_seed(config), **options)


def test_the_jth_agent_of_each_class_is_in_convoy_j_mod_convoys():
    classes = torch.tensor([0, 1, 2, 0, 0, 1, 2])
    assert convoy_of_agents(classes, 2).tolist() == [0, 0, 0, 1, 0, 1, 1]
    assert convoy_of_agents(classes, 1).tolist() == [0] * 7
