"""leaderboard.figures: the running-best curve on a known run, and the seeds figure as a PNG."""

import matplotlib.image
import numpy as np
import pandas as pd

from leaderboard.figures import (PAPER_FIGURES, layouts_played, median_front, one_point_learners, paper_figures,
                                 plot_lineage, plot_seeds)
from leaderboard.metrics import running_best
from leaderboard.score import lineage_rows


def _metrics(frames, best):
    return pd.DataFrame({"frames": frames, "best_refined_fraction": best})


def test_running_best_holds_the_best_so_far_between_generations():
    run = _metrics([100, 200, 300, 400], [0.0, 0.25, 0.125, 0.5])
    grid = np.array([0, 99, 100, 250, 300, 399, 400, 1000])
    assert running_best(run, grid).tolist() == [0.0, 0.0, 0.0, 0.25, 0.25, 0.25, 0.5, 0.5]


def test_plot_seeds_writes_one_png_for_several_groups(tmp_path):
    groups = {}
    for label, scale in (("a", 0.5), ("b", 1.0)):
        groups[label] = []
        for seed in range(2):
            run = tmp_path / f"{label}{seed}"
            run.mkdir()
            _metrics(np.arange(1, 11) * 100, scale * np.linspace(0, 1, 10) * (seed + 1) / 2).to_csv(
                run / "metrics.csv", index=False)
            (run / "config.json").write_text("{}")  # a run from scratch: its curve starts at 0
            groups[label].append(run)
    out = plot_seeds(groups, tmp_path / "seeds.png")
    image = matplotlib.image.imread(out)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and image.shape[0] > 100 and image.shape[1] > 100
    lines = pd.DataFrame({"learner": ["planner"] * 2, "best_refined_end": [1.0, 1.0]})
    with_lines = plot_seeds(groups, tmp_path / "lines.png", "with a reference", lines)
    assert with_lines.read_bytes() != out.read_bytes()


def test_lineage_rows_count_descendants_and_keep_one_island():
    # Archive member 0 (a mutation) grew ES products 1 and 2; 2 grew 3; a product of another island (4) is left out.
    lineage = pd.DataFrame({"id": [0, 1, 2, 3, 4], "class": [1, 1, 1, 1, 0],
                            "origin": ["mutation+ppo", "es", "es", "es", "es"], "generation": [0, 1, 1, 2, 2],
                            "parents": ["", "0", "0", "2", "0"], "n_teams": [1, 1, 0, 1, 1],
                            "mean_phi_0": [2.0, 4.0, np.nan, 0.0, 1.0], "mean_phi_1": [1.0, 0.0, np.nan, 2.0, 1.0]})
    tree = lineage_rows(lineage, island=1, key={"preset": "c3", "learner": "moiim", "seed": 0},
                        bounds=np.array([4.0, 2.0]), weights=np.array([0.2, 0.8]))
    assert tree["id"].tolist() == [0, 1, 2, 3] and tree["parent"].tolist() == [-1, 0, 0, 2]
    assert tree["descendants"].tolist() == [3, 0, 1, 0]
    np.testing.assert_allclose(tree["fitness"], [0.2 * 0.5 + 0.8 * 0.5, 0.2, np.nan, 0.8])


def test_paper_figures_from_stored_results(tmp_path):
    frames = np.arange(0, 100_001, 25_000)
    presets = ("c3", "c4-wholemap")  # one of each figure and task family
    curves = pd.concat([pd.DataFrame({"preset": preset, "learner": learner, "seed": seed, "frames": frames,
                                      "best_refined": np.linspace(0, 0.1 * (seed + 1), len(frames)),
                                      "mu_rover": 0.5, "mu_excavator": 0.25, "mu_refiner": 0.25})
                        for preset in presets for learner in ("moiim", "nsga2", "nsga2@3M") for seed in (0, 1)
                        if preset == "c3" or "@" not in learner])
    fronts = pd.concat([pd.DataFrame({"preset": preset, "learner": ["moiim"] * 3 + ["nsga2"] * 2,
                                      "seed": [0, 0, 1, 0, 1], "phi0_norm": [0.9, 0.2, 0.5, 0.3, 0.1],
                                      "phi1_norm": [0.1, 0.8, 0.5, 0.3, 0.2]}) for preset in presets])
    runs = pd.DataFrame({"preset": list(presets), "learner": "planner", "seed": 0, "best_refined_end": 1.0,
                         "source": "reference"})
    lineage = pd.DataFrame({"preset": "c3", "learner": "moiim", "seed": 0, "island": 1, "id": [0, 1, 2],
                            "parent": [-1, 0, 0], "origin": ["init", "es", "es"], "generation": [0, 1, 2],
                            "descendants": [2, 0, 0], "fitness": [0.1, np.nan, 0.3]})
    for name, table in (("curves", curves), ("fronts", fronts), ("runs", runs), ("lineage", lineage)):
        table.to_csv(tmp_path / f"{name}.csv", index=False)
    (tmp_path / "figures").mkdir()
    (tmp_path / "figures" / "fig3_c3-wholemap_fronts.png").write_bytes(b"left by earlier results")
    (tmp_path / "figures" / "mine.png").write_bytes(b"not one of these figures")
    written = paper_figures(tmp_path)
    assert sorted(p.name for p in written) == sorted([
        "fig3_c3_refined.png", "fig3_c3_fronts.png", "fig6_c3_lineage.png", "c3_longer_runs_refined.png",
        "fig4_c4-wholemap_refined.png", "fig4_c4-wholemap_fronts.png", "fig5_composition.png"])
    assert {p.name for p in written} <= set(PAPER_FIGURES) | {"c3_longer_runs_refined.png"}
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in written)
    assert sorted(p.name for p in (tmp_path / "figures").glob("*.png")) == sorted(
        [p.name for p in written] + ["mine.png"])  # the stale figure of a known name is gone, the other kept

    # fronts of one point on every seed: no fronts figure (the page names those learners)
    fronts.groupby(["preset", "learner", "seed"]).head(1).to_csv(tmp_path / "fronts.csv", index=False)
    assert not [p for p in paper_figures(tmp_path) if p.name.endswith("_fronts.png")]
    assert one_point_learners(fronts[fronts["preset"] == "c3"]) == ["nsga2"]  # one point a seed; moiim: two on 0


def test_a_figure_draws_the_references_of_the_layouts_its_runs_played():
    references = pd.DataFrame({"learner": "greedy-reactive", "seed": range(5),
                               "best_refined_end": [0.625, 0.4375, 0.5625, 0.1875, 0.5]})
    longer_runs = pd.DataFrame({"learner": "ippo@10M", "seed": [0, 0, 1, 1], "frames": [0, 10, 0, 10]})
    assert layouts_played(references, longer_runs)["best_refined_end"].mean() == 0.53125  # not 0.4625, all five


def test_median_front_is_what_half_of_the_seeds_attain():
    fronts = pd.DataFrame({"seed": [0, 0, 1, 2], "phi0_norm": [1.0, 0.0, 0.5, 0.2],
                           "phi1_norm": [0.0, 1.0, 0.5, 0.2]})
    # Fronts {(1, 0), (0, 1)}, {(0.5, 0.5)}, {(0.2, 0.2)}: (0.5, 0) and (0, 0.5) are attained by seeds 0 and 1,
    # (0.2, 0.2) by seeds 1 and 2, and nothing beyond them by two seeds.
    np.testing.assert_allclose(median_front(fronts), [[0.0, 0.5], [0.2, 0.2], [0.5, 0.0]])


def test_the_lineage_tree_of_a_chain_deeper_than_the_recursion_limit(tmp_path):
    depth = 3000  # ES products grown from ES products, as in long runs
    lineage = pd.DataFrame({"preset": "c3", "learner": "moiim", "seed": 0, "island": 1, "id": range(depth),
                            "parent": range(-1, depth - 1), "origin": ["init"] + ["es"] * (depth - 1),
                            "generation": range(depth), "descendants": range(depth - 1, -1, -1),
                            "fitness": [np.nan] + [0.5] * (depth - 1)})
    assert plot_lineage(lineage, tmp_path / "tree.png").exists()
