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


def test_a_ladder_of_other_rungs_keeps_the_stored_rows_of_the_rungs_it_did_not_measure(tmp_path):
    stored = pd.DataFrame({"rung": ["c3", "c3", "c4"], "method": ["planner", "reactive", "planner"],
                           "per_seed": ["1.0 1.0", "0.0 0.5", "1.0 1.0"], "layout_seeds": ["0 1"] * 3})
    stored.to_csv(tmp_path / "ladder.csv", index=False)
    new = pd.DataFrame({"rung": ["c3-wholemap", "c4"], "method": ["reactive", "planner"],
                        "per_seed": ["0.5 0.5", "0.9 1.0"], "layout_seeds": ["0 1"] * 2})
    merged = ladder.keep_other_rungs(new, tmp_path / "ladder.csv")
    assert merged[["rung", "method", "per_seed"]].values.tolist() == [
        ["c3", "planner", "1.0 1.0"], ["c3", "reactive", "0.0 0.5"], ["c4", "planner", "0.9 1.0"],
        ["c3-wholemap", "reactive", "0.5 0.5"]]  # c4 measured again replaces its rows; mining_env's preset order
    assert ladder.keep_other_rungs(new, tmp_path / "none.csv").equals(new)
