"""leaderboard.claims: each claim's verdict on known per-seed values, paired by seed."""

import pandas as pd

from leaderboard.claims import CLAIMS, Results, judge, claims_table

CLAIM = {claim.name: claim for claim in CLAIMS}


def results(refined: dict, curves=None, fronts=None, lineage=None) -> Results:
    """Runs of preset ``c3`` with ``best_refined_1.5M`` per learner, one value per seed."""
    runs = pd.DataFrame([{"preset": "c3", "learner": learner, "seed": seed, "best_refined_1.5M": value,
                          "source": "sweep"} for learner, values in refined.items() for seed, value in enumerate(values)])
    empty = pd.DataFrame(columns=["preset", "learner", "seed"])
    return Results(runs, curves if curves is not None else empty, fronts if fronts is not None else empty,
                   lineage if lineage is not None else empty)


def test_an_ordering_holds_only_when_every_comparison_is_above_zero_seed_by_seed():
    ahead = {"moiim": [0.5, 0.6, 0.7, 0.5, 0.6], "moaim": [0.3, 0.4, 0.5, 0.3, 0.4],
             **{name: [0.1, 0.2, 0.3, 0.1, 0.2] for name in ("mrl", "nsga2", "spea2")}}
    row = judge(CLAIM["fig3"], results(ahead), "c3")
    assert row["verdict"] == "holds" and "moiim - moaim: 20.0 [20.0, 20.0]" in row["evidence"]
    reversed_ = {**ahead, "moiim": [0.0] * 5}
    assert judge(CLAIM["fig3"], results(reversed_), "c3")["verdict"] == "does not hold"
    # a paired difference that is sometimes positive and sometimes negative
    noisy = {**ahead, "moaim": [0.6, 0.3, 0.8, 0.2, 0.7]}
    assert judge(CLAIM["fig3"], results(noisy), "c3")["verdict"] == "cannot be told apart"
    # equal on every seed: the claimed order is absent
    tied = {name: [0.0] * 5 for name in ahead}
    row = judge(CLAIM["fig3"], results(tied), "c3")
    assert row["verdict"] == "does not hold" and "(equal on every seed)" in row["evidence"]


def test_a_claim_is_tested_only_where_its_learners_have_runs():
    assert judge(CLAIM["fig3"], results({"moiim": [0.1], "moaim": [0.0]}), "c3") is None
    assert claims_table(results({"moiim": [0.1]})).empty


def test_the_measures_of_figures_4_to_6_read_the_curves_fronts_and_lineage():
    frames = [0, 500_000, 1_000_000, 1_500_000]
    curves = pd.DataFrame([{"preset": "c4", "learner": learner, "seed": seed, "frames": f, "best_refined": best,
                            "mu_rover": rover, "mu_excavator": (1 - rover) / 2, "mu_refiner": (1 - rover) / 2}
                           for learner, curve, rover in (("moiim-chebyshev", [0, 0.5, 0.5, 0.5], 0.5),
                                                         ("moiim", [0, 0, 0.5, 0.5], 1 / 3),
                                                         ("moiim-uniform", [0, 0, 0, 0.5], 0.3),
                                                         ("moiim-uniform-pf", [0, 0, 0, 0], 0.3))
                           for seed in range(3) for f, best in zip(frames, curve)])
    fronts = pd.DataFrame([{"preset": "c4", "learner": learner, "seed": seed, "phi0_norm": x, "phi1_norm": y}
                           for learner, points in (("moiim", [(0.0, 0.5), (0.5, 0.0)]), ("moiim-uniform", [(0.2, 0.2)]),
                                                   ("moiim-uniform-pf", [(0.2, 0.2)]), ("moiim-chebyshev", [(0.1, 0.3)]))
                           for seed in range(3) for x, y in points])
    lineage = pd.DataFrame({"preset": "c4", "learner": "moiim", "seed": 0, "id": [0, 1, 2, 3],
                            "parent": [-1, 0, 0, 1]})
    found = claims_table(Results(pd.DataFrame(columns=["preset", "learner", "seed", "source", "best_refined_1.5M"]),
                                curves, fronts, lineage)).set_index("claim")
    # the areas: Chebyshev 2/3 of the budget at 0.5, biased 1/3: Chebyshev is fastest on every seed
    assert found.loc["fig4-fastest", "verdict"] == "holds"
    assert "moiim-chebyshev 33.3 [33.3, 33.3]" in found.loc["fig4-fastest", "evidence"]
    assert found.loc["fig4-widest", "verdict"] == "holds"  # extent 1.0 against single points
    assert found.loc["fig5-equal", "verdict"] == "holds"  # biased's mu is a third each
    assert found.loc["fig5-rovers", "verdict"] == "holds"  # 0.5 against 1/3
    assert found.loc["fig6-branch", "verdict"] == "holds"  # node 0 has two children
    assert "moiim 0.500" in found.loc["fig6-branch", "evidence"]
