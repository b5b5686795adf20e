"""Fixtures that count the frames a learner really plays, by wrapping the engine or the team evaluator."""

import pytest

from mining_env.engine import BatchedMiningEngine
from moiim.evaluation import TeamEvaluator


@pytest.fixture
def engine_steps(monkeypatch):
    """``{"frames": n}``: every engine step of every episode taken while the test runs."""
    counted = {"frames": 0}
    step = BatchedMiningEngine.step

    def counting(self, actions):
        counted["frames"] += self.batch_size
        return step(self, actions)

    monkeypatch.setattr(BatchedMiningEngine, "step", counting)
    return counted


@pytest.fixture
def episodes_played(monkeypatch):
    """The frames of each ``TeamEvaluator.evaluate`` call made while the test runs, in order."""
    played = []
    evaluate = TeamEvaluator.evaluate

    def counting(self, classes, vectors, record=False):
        played.append(len(classes) * self.config.max_steps)
        return evaluate(self, classes, vectors, record)

    monkeypatch.setattr(TeamEvaluator, "evaluate", counting)
    return played
