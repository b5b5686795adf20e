"""Migration: the islands' progress enters the mainland (alg. 2, lines 13-14; paper 3.3).

The ``e`` elite teams stay; every other team is replaced by a team sampled from the elite archives
``A_i^E`` with the composition distribution ``mu`` (each slot: a class from ``Categorical(mu)``, then a policy of
that class uniformly from its archive; :func:`moiim.teams.sample_teams`).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from moiim.teams import Teams, sample_teams


def migrate(teams: Teams, n_elites: int, pools: Sequence[np.ndarray], mu: np.ndarray,
            rng: np.random.Generator, shared: bool = False, classes: np.ndarray | None = None) -> Teams:
    """``teams[:n_elites]`` (the elites, first in a population from :func:`moiim.mainland.next_generation`)
    followed by ``len(teams) - n_elites`` teams drawn from ``pools`` (the ids of ``A_i^E``, per class) with
    ``mu`` (``shared``: one policy per class per team; ``classes``: one composition for every team; see
    :func:`moiim.teams.sample_teams`)."""
    if isinstance(n_elites, bool) or not isinstance(n_elites, (int, np.integer)) or not 0 <= n_elites <= len(teams):
        raise ValueError(f"n_elites={n_elites!r} is invalid: expected an integer in 0..{len(teams)} (population)")
    new = sample_teams(len(teams) - n_elites, teams.team_size, mu, pools, rng, shared, classes)
    return Teams.concatenate([teams[:n_elites], new])
