"""moiim.run.plot: a run's training.png, with MOI-IM's island row where the run has islands.csv."""

import matplotlib.image
import numpy as np
import pandas as pd

from moiim.run.plot import plot_run


def test_plot_run_draws_the_island_row_with_or_without_the_ddpg_measure(tmp_path):
    """A run from before ``ddpg_toward_ore`` was measured still gets its figure, with that panel marked empty."""
    from moiim.diagnostics import ISLAND_COLUMNS

    frames = np.arange(1, 11) * 100
    metrics = pd.DataFrame({"frames": frames, "best_refined_fraction": np.linspace(0, 0.5, 10)}).assign(
        hypervolume=0.1, elite_slots_island=0.2, elite_slots_island_lineage=0.5)
    islands = pd.DataFrame([{column: 0.5 for column in ISLAND_COLUMNS} | {"frames": f, "class": name}
                            for f in frames for name in ("rover", "excavator", "refiner")])
    sizes = []
    for name, table in (("new", islands), ("old", islands.drop(columns=["ddpg_toward_ore", "ddpg_saturation"]))):
        run = tmp_path / name
        run.mkdir()
        metrics.to_csv(run / "metrics.csv", index=False)
        table.to_csv(run / "islands.csv", index=False)
        sizes.append(matplotlib.image.imread(plot_run(run)).shape)
    assert sizes[0] == sizes[1] and sizes[0][0] > 800  # two rows of panels, both times
