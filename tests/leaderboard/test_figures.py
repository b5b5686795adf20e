"""leaderboard.figures: the running-best curve on a known run, and the seeds figure as a PNG."""

import matplotlib.image
import numpy as np
import pandas as pd

from leaderboard.figures import plot_seeds, running_best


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
            groups[label].append(run)
    out = plot_seeds(groups, tmp_path / "seeds.png")
    image = matplotlib.image.imread(out)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and image.shape[0] > 100 and image.shape[1] > 100
