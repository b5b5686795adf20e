"""baselines.ladder: a shortened run prints the table, writes the CSV and the figure, and resumes from its cache."""

import pandas as pd

from baselines import ladder


def test_a_short_ladder_writes_its_table_and_figure_and_reuses_its_cache(tmp_path, capsys, monkeypatch):
    out, cache = tmp_path / "ladder.csv", tmp_path / "cache"
    argv = ["--rungs", "c1", "--seeds", "0", "1", "--frames", "1000", "2000", "--ceiling-layouts", "1",
            "--out", str(out), "--cache", str(cache)]
    ladder.main(argv)
    table = pd.read_csv(out)
    methods = ["planner, layouts 0-0", "planner", "reactive", "reactive, best headings"]
    methods += [v.name for v in ladder.SEARCH_VARIANTS]
    assert list(dict.fromkeys(table.method)) == methods
    random_rows = table[table.method.str.startswith("random")]
    assert random_rows.frames.tolist() == [1000, 2000] * len(ladder.SEARCH_VARIANTS)
    assert (table.rung == "c1").all() and (table.env_id == "mining_env/CooperativeMiningC1-v0").all()
    planner = table[table.method == "planner"].iloc[0]
    assert planner["min"] >= 0.95 and planner.layout_seeds == "0 1" and len(planner.per_seed.split()) == 2
    reactive = table.set_index("method")["mean"]
    assert reactive["reactive"] <= reactive["reactive, best headings"] <= planner["mean"]
    assert out.with_suffix(".png").stat().st_size > 0
    assert "c1 (mining_env/CooperativeMiningC1-v0)" in capsys.readouterr().out

    def measured_again(*args, **kwargs):
        raise AssertionError("a cached cell was measured again")

    for name in ("planner_score", "reactive_score", "best_heading_search", "random_search"):
        monkeypatch.setattr(ladder, name, measured_again)
    ladder.main(argv)
    assert pd.read_csv(out).equals(table)
