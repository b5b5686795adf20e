"""moiim.diagnostics: the measurements of every run, on known answers and on a real tiny run."""

import math

import numpy as np
import pandas as pd
import torch

from mining_env.config import QUADRANT_HEADINGS
from moiim.diagnostics import (BEST_TEAM_COLUMNS, ISLAND_COLUMNS, MIN_QUADRANT_STATES, action_change,
                               operator_checks, operator_summary, slot_shares, team_origins, toward_ore)
from moiim.policy import Actor, actor_to_vector, n_parameters
from moiim.registry import PolicyRegistry
from moiim.teams import Teams


def constant_actor(action):
    """Flat weights of an actor whose output is ``tanh(bias)`` whatever it sees: every weight 0 but the last
    layer's bias."""
    vector = torch.zeros(n_parameters())
    vector[-3:] = torch.atanh(torch.tensor(action))
    return vector


def test_action_change_is_the_mean_absolute_difference_of_actions():
    states = torch.randn(50, 20, generator=torch.Generator().manual_seed(0))
    reference = constant_actor([0.5, -0.5, 0.0])
    others = torch.stack([constant_actor([0.5, -0.5, 0.0]), constant_actor([0.2, 0.1, 0.9])])
    change = action_change(others, reference, states)
    assert change[0] == 0.0
    assert math.isclose(change[1], (0.3 + 0.6 + 0.9) / 3, rel_tol=1e-5)


def go_to_ore_actor():
    """Flat weights of an actor that heads for whichever ore quadrant it senses: the first hidden unit of each
    quadrant adds its iron and calcite sensors, the next layers pass it on (ReLU of a non-negative number), and
    the output moves toward the quadrant's middle, saturated."""
    actor = Actor()
    with torch.no_grad():
        for p in actor.parameters():
            p.zero_()
        first, *middle, last = [m for m in actor.net if isinstance(m, torch.nn.Linear)]
        for q in range(4):
            first.weight[q, 12 + q] = first.weight[q, 16 + q] = 1.0
            for layer in middle:
                layer.weight[q, q] = 1.0
            last.weight[:2, q] = 100.0 * torch.tensor(QUADRANT_HEADINGS[q])
    return actor_to_vector(actor)


def ore_states(quadrants, per_quadrant, generator):
    """``per_quadrant`` states for each of ``quadrants``, each sensing ore (iron or calcite) there only, with
    random agent sensors."""
    states = torch.rand(len(quadrants) * per_quadrant, 20, generator=generator)
    states[:, 12:] = 0
    for i, q in enumerate(quadrants):
        rows = slice(i * per_quadrant, (i + 1) * per_quadrant)
        states[rows, 12 + q + 4 * (i % 2)] = 0.5 + torch.rand(per_quadrant, generator=generator)
    return states


def test_toward_ore_scores_the_go_to_ore_primitive_one_and_a_constant_heading_one_over_the_quadrants():
    generator = torch.Generator().manual_seed(0)
    everywhere = ore_states([0, 1, 2, 3], MIN_QUADRANT_STATES, generator)
    nothing = everywhere.clone()
    nothing[:, 12:] = 0
    states = torch.cat([everywhere, nothing])  # states that sense no ore do not count
    assert toward_ore(go_to_ore_actor(), states) == (1.0, 1 / 3)  # dx, dy saturated on the ore states (half)
    assert toward_ore(constant_actor([0.5, -0.5, 0.0]), states) == (0.25, 0.0)  # right in quadrant 3 only
    assert toward_ore(constant_actor([-0.9999, 0.9999, 0.0]), states) == (0.25, 2 / 3)
    two = ore_states([1, 3], MIN_QUADRANT_STATES, generator)
    assert toward_ore(constant_actor([0.5, -0.5, 0.0]), two)[0] == 0.5
    sparse = ore_states([0, 2], MIN_QUADRANT_STATES - 1, generator)  # too few states in any quadrant
    assert math.isnan(toward_ore(go_to_ore_actor(), sparse)[0])


def test_slot_shares_and_team_origins_count_slots_by_where_their_policy_came_from():
    reg = PolicyRegistry(n_parameters())
    v = torch.zeros(4, n_parameters())
    reg.add(v[:2], 0, "init", 0)                  # 0, 1
    reg.add(v[2], 0, "es", 1, [(0,)])              # 2
    reg.add(v[3], 0, "mutation", 2, [(2,)])        # 3: descends from the ES product
    teams = Teams(np.array([[0, 2, 2, 3], [1, 1, 3, 3]]), np.zeros((2, 4), dtype=np.int64))
    assert slot_shares(reg, teams) == {"elite_slots_island": 2 / 8, "elite_slots_island_lineage": 5 / 8}
    counts = team_origins(reg, teams.ids[0])
    assert (counts["slots_init"], counts["slots_es"], counts["slots_mutation"], counts["slots_ddpg"]) == (1, 2, 1, 0)
    assert counts["slots_island_lineage"] == 3
    assert set(counts) == set(BEST_TEAM_COLUMNS[5:])


def test_a_run_writes_its_island_diagnostics_and_best_teams(tmp_path, capsys):
    from tests.moiim.test_train import FRAMES_PER_GENERATION, tiny_config
    from moiim.run.loop import train
    from moiim.train import MOIIM

    config = tiny_config(total_frames=9 * FRAMES_PER_GENERATION, shared_class_policy=True, init_scale=10.0)
    metrics = train(MOIIM, config, tmp_path, progress=False)
    islands = pd.read_csv(tmp_path / "islands.csv")
    assert tuple(islands.columns) == ISLAND_COLUMNS
    periods = islands["generation"].unique()
    assert len(periods) >= 3 and (islands.groupby("generation").size() == 3).all()  # one row per island
    assert set(islands["class"]) == {"rover", "excavator", "refiner"}
    measured = islands[["es_latent_distance", "es_action_change", "mutation_action_change", "utility_es",
                        "utility_ddpg"]]
    assert np.isfinite(measured.to_numpy()).all() and (measured.to_numpy() >= 0).all()
    assert (islands["es_action_change"] > 0).all()  # an ES product acts differently from its parent
    for share in ("ddpg_toward_ore", "ddpg_saturation"):
        assert islands[share].dropna().between(0, 1).all()
    assert ((0 <= metrics["elite_slots_island"]) & (metrics["elite_slots_island"]
                                                    <= metrics["elite_slots_island_lineage"])).all()
    assert metrics["elite_slots_island_lineage"].max() <= 1
    best = pd.read_csv(tmp_path / "best_teams.csv")
    assert tuple(best.columns) == BEST_TEAM_COLUMNS
    assert (np.diff(best["refined_fraction"]) > 0).all() and (best["refined_fraction"] > 0).all()
    if len(best):
        assert metrics["best_refined_fraction"].max() == best["refined_fraction"].iloc[-1]
        slots = best[[f"slots_{o}" for o in ("init", "crossover", "mutation", "crossover+mutation", "es", "ddpg")]]
        assert (slots.sum(axis=1) == 16).all()
    summary = operator_summary([tmp_path])
    assert summary["class"].tolist() == ["rover", "excavator", "refiner"]
    assert (summary["periods"] == len(periods)).all()
    for share in ("novel", "moves"):
        assert summary[share].between(0, 1).all()
    assert summary["toward_ore"].iloc[0] == islands.loc[islands["class"] == "rover", "ddpg_toward_ore"].median() \
        or summary["toward_ore"].isna().iloc[0]
    rover = islands[islands["class"] == "rover"]
    assert summary["moves"].iloc[0] == (rover["es_action_change"] >= rover["mutation_action_change"]).mean()
    first = metrics["frames"].iloc[periods[0] - 1]  # the frames at the end of the first period's generation
    assert (operator_summary([tmp_path], frames=first)["periods"] == 1).all()
    islands.drop(columns=["ddpg_toward_ore", "ddpg_saturation"]).to_csv(tmp_path / "islands.csv", index=False)
    assert operator_summary([tmp_path])["toward_ore"].isna().all()  # a run from before the measure was taken

    from moiim.__main__ import main

    assert main(["diagnose", str(tmp_path)]) == 0
    printed = capsys.readouterr().out
    assert "action_ratio" in printed and "pairs_passing" in printed


def test_operator_checks_count_the_pairs_that_pass_in_more_than_half_of_their_periods():
    summary = pd.DataFrame({"novel": [0.6, 0.5, 0.4], "moves": [1.0, 0.51, 0.0]})
    checks = operator_checks(summary).set_index("check")
    assert checks["pairs_passing"].tolist() == [1, 2] and (checks["pairs"] == 3).all()
