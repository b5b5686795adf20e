"""baselines.reactive: the greedy-reactive policy reads the 20 sensors as documented, gives valid deterministic
actions through the engine, and refines ores on the easiest rung (SPEC 4.4)."""

import pytest
import torch

from baselines.reactive import GreedyReactivePolicy, reactive_score
from mining_env.config import OBS_DIM, layout_for_seed, make_config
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


@pytest.mark.parametrize("options, match", [
    (dict(agent_classes=torch.tensor([0, 3])), "agent_classes"),
    (dict(agent_classes=torch.tensor([0]), explore_heading=(0.0, 0.0)), "explore_heading"),
    (dict(agent_classes=torch.tensor([0]), settle_density=0.0), "settle_density"),
    (dict(agent_classes=torch.tensor([0]), follow_density=float("inf")), "follow_density"),
])
def test_bad_options_raise(options, match):
    with pytest.raises(ValueError, match=match):
        GreedyReactivePolicy(**options)
