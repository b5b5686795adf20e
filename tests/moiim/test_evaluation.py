import numpy as np
import torch

from mining_env.config import layout_for_seed
from moiim.config import preset_config
from moiim.evaluation import TeamEvaluator
from moiim.policy import random_vectors


def test_batches_evaluated_together_get_what_each_gets_alone_bit_for_bit():
    """Actors repeat within and across the batches (as a shared class policy and the ES teams' unchanged slots
    do), so that an actor's rows are grouped into one product (moiim.policy.GroupedPolicyStack) in a batch but
    never across batches."""
    env = preset_config("paper-c1").env_config().replace(max_steps=12)
    layout = layout_for_seed(env)
    evaluator = TeamEvaluator(env, layout)
    rng, generator = np.random.default_rng(0), torch.Generator().manual_seed(0)
    actors = random_vectors(6, generator, scale=5.0)
    batches = [(rng.integers(0, 3, (b, layout.n_agents)),
                actors[torch.from_numpy(rng.integers(0, 6, b * layout.n_agents))]) for b in (4, 1, 3)]
    together = evaluator.evaluate_together(batches, record=True)
    for (classes, vectors), shared in zip(batches, together):
        alone = evaluator.evaluate(classes, vectors, record=True)
        assert shared.frames == shared.rollout.frames == alone.frames
        for name in ("phi", "phi_normalised", "refined_fraction", "class_credits"):
            assert np.array_equal(getattr(shared, name), getattr(alone, name))
        for name in ("obs", "actions", "next_obs", "utility", "team_fitness", "ores_refined", "class_credits"):
            assert torch.equal(getattr(shared.rollout, name), getattr(alone.rollout, name))
