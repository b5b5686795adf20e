"""leaderboard.validate: a run directory as the learners write it passes; each way of breaking one is refused with
a message that names the run, the file, the field or row, and what is allowed; nothing is ever unpickled.

The valid runs are real: one random-search run (on the c1 rung, so that its front has several teams with
objectives above 0) and one MOI-IM run on c3, made once per module by the two CLIs. Each test breaks a copy."""

import json
import pickle
import re
import shutil

import numpy as np
import pandas as pd
import pytest
import torch

from baselines.__main__ import main as baselines_main
from leaderboard.validate import REQUIRED_FILES, SubmissionError, ValidatedRun, validate_run
from mining_env import ENV_VERSION
from mining_env.config import fitness_bounds, layout_for_seed, make_config
from moiim.__main__ import main as moiim_main

SCORING = ["--preset", "c1", "--seed", "2", "--set", "init_scale=10"]
"""The rung, and a layout, on which random teams refine ores within 6,400 frames: a front above (0, 0)."""


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("runs")
    assert baselines_main(["train", "random-search", "--frames", "6400", *SCORING,
                           "--out", str(root / "baseline"), "--quiet"]) == 0
    assert moiim_main(["train", "--preset", "demo", "--frames", "5000", "--out", str(root / "moiim"),
                       "--quiet"]) == 0
    return root


@pytest.fixture(params=["baseline", "moiim"])
def kind(request):
    return request.param


def copy_run(runs, kind, tmp_path):
    # checkpoint.pt is not read by validate_run, and MOI-IM's is ~100 MB
    return shutil.copytree(runs / kind, tmp_path / kind, ignore=shutil.ignore_patterns("checkpoint.pt"))


@pytest.fixture
def baseline(runs, tmp_path):
    return copy_run(runs, "baseline", tmp_path)


@pytest.fixture
def moiim(runs, tmp_path):
    return copy_run(runs, "moiim", tmp_path)


@pytest.fixture
def run(runs, kind, tmp_path):
    return copy_run(runs, kind, tmp_path)


def edit_config(run, **changes):
    """Set (or, with ``None``, remove) top-level fields of ``config.json``."""
    values = json.loads((run / "config.json").read_text())
    for name, value in changes.items():
        if value is None:
            values.pop(name, None)
        else:
            values[name] = value
    (run / "config.json").write_text(json.dumps(values))


def edit_csv(run, name, change):
    """Rewrite the table ``name`` as ``change(table)``."""
    change(pd.read_csv(run / name)).to_csv(run / name, index=False)


def set_cell(run, name, row, column, value):
    """Set one value of the table ``name`` (``row`` counted from 0), whatever the column's type."""
    edit_csv(run, name, lambda table: table.assign(**{column: table[column].astype(object).mask(table.index == row,
                                                                                                   value)}))


def refused(run, message):
    """``validate_run`` fails with a message that names the run directory and contains ``message`` (a regex)."""
    return pytest.raises(SubmissionError, match=re.escape(f"{run}: ") + message)


# -- what passes ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("kind, algorithm, preset, seed, total_frames", [
    ("baseline", "random-search", "c1", 2, 6400), ("moiim", "moiim", "c3", 0, 5000)])
def test_the_runs_the_learners_write_pass(runs, kind, algorithm, preset, seed, total_frames):
    stored = json.loads((runs / kind / "config.json").read_text())
    assert stored["env_version"] == ENV_VERSION  # both writers record it
    validated = validate_run(runs / kind)
    frames = int(pd.read_csv(runs / kind / "metrics.csv")["frames"].iloc[-1])
    assert validated == ValidatedRun(path=runs / kind, algorithm=algorithm, env_preset=preset, seed=seed, frames=frames,
                                     total_frames=total_frames,
                                     config={k: v for k, v in stored.items() if k not in ("algorithm", "env_version")},
                                     replayed=validated.replayed)
    assert validated.replayed.startswith("front of ") and "the best team replayed" in validated.replayed
    if kind == "moiim":  # it ends at the end of the generation that reaches its budget, past it
        assert frames > total_frames


def test_the_baseline_front_is_not_trivial(runs):
    # so that the front's checks (normalisation against the layout's bounds) are exercised on real values
    front = pd.read_csv(runs / "baseline" / "pareto_front.csv")
    assert (front[["phi0", "phi1"]].to_numpy() > 0).any(axis=1).all()


def test_a_link_inside_the_run_is_fine(baseline):
    (baseline / "metrics_copy.csv").symlink_to(baseline / "metrics.csv")
    validate_run(baseline)


# -- the directory ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", REQUIRED_FILES)
def test_a_missing_file_is_named(baseline, name):
    (baseline / name).unlink()
    with refused(baseline, re.escape(f"{name} is missing; expected a run directory")):
        validate_run(baseline)


def test_a_link_outside_the_run_is_refused(baseline, tmp_path):
    outside = tmp_path / "elsewhere.csv"
    shutil.move(baseline / "metrics.csv", outside)
    (baseline / "metrics.csv").symlink_to(outside)
    message = f"metrics.csv is a symbolic link to {outside.resolve()}, outside the run directory"
    with refused(baseline, re.escape(message)):
        validate_run(baseline)


# -- config.json ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("text, message", [("{'seed': 0}", "config.json is not valid JSON"),
                                           ("[1, 2]", "config.json holds a JSON list; expected an object")])
def test_config_json_must_be_a_json_object(baseline, text, message):
    (baseline / "config.json").write_text(text)
    with refused(baseline, re.escape(message)):
        validate_run(baseline)


def test_an_unknown_algorithm_is_refused(baseline):
    edit_config(baseline, algorithm="ppo")
    with refused(baseline, re.escape("config.json field 'algorithm' is 'ppo'; expected one of moiim, nsga2, spea2, "
                                     "moaim, mrl, ippo, mappo, random-search")):
        validate_run(baseline)


def test_an_unknown_preset_is_refused(run):
    edit_config(run, env_preset="c9")
    with refused(run, re.escape("config.json field 'env_preset' is 'c9'; expected one of c1, c1-wholemap, c2, ")):
        validate_run(run)


def test_a_run_on_changed_rules_is_refused(run):
    edit_config(run, env_overrides={"coupling": 1})
    with refused(run, re.escape("config.json field 'env_overrides' is {'coupling': 1}; expected {}: the leaderboard "
                                "ranks runs on the presets' own rules")):
        validate_run(run)


def test_a_run_without_an_env_version_is_one_written_before_it_was_recorded(run):
    edit_config(run, env_version=None)
    with refused(run, re.escape("config.json has no 'env_version': it was written before runs recorded")):
        validate_run(run)


def test_another_env_version_is_refused(run):
    edit_config(run, env_version="v1")
    with refused(run, re.escape(f"config.json field 'env_version' is 'v1'; expected {ENV_VERSION!r}")):
        validate_run(run)


@pytest.mark.parametrize("seed", [-1, 1.5, "0", True])
def test_the_seed_is_an_integer_at_least_0(run, seed):
    edit_config(run, seed=seed)
    with refused(run, re.escape(f"config.json field 'seed' is {seed!r}; expected an integer >= 0")):
        validate_run(run)


@pytest.mark.parametrize("kind, changes, message", [
    ("moiim", {"population_size": 0}, "not a valid TrainConfig (the config of moiim): TrainConfig.population_size=0"),
    ("baseline", {"batch_size": 0}, "not a valid RandomSearchRunConfig (the config of random-search): "
                                    "RandomSearchRunConfig.batch_size=0"),
    ("baseline", {"algorithm": "moiim"}, "not a valid TrainConfig (the config of moiim): TrainConfig has no field(s)")])
def test_bad_field_values_are_reported_by_the_learners_config(run, changes, message):
    edit_config(run, **changes)
    with refused(run, re.escape(f"config.json is {message}")):
        validate_run(run)


def test_a_config_without_an_algorithm_is_refused(baseline):
    edit_config(baseline, algorithm=None)
    with refused(baseline, re.escape("config.json field 'algorithm' is None; expected one of moiim, nsga2")):
        validate_run(baseline)


# -- metrics.csv ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("kind, column", [("baseline", "frames"), ("moiim", "hypervolume"),
                                          ("baseline", "front_size"), ("moiim", "front_size")])
def test_a_missing_metrics_column_is_named(run, column):
    edit_csv(run, "metrics.csv", lambda table: table.drop(columns=column))
    with refused(run, re.escape(f"metrics.csv has no column(s) {column}; expected at least generation, frames")):
        validate_run(run)


@pytest.mark.parametrize("column, value, shown", [("best_refined_fraction", np.nan, "nan"),
                                                  ("hypervolume", np.inf, "inf"), ("wall_seconds", "soon", "'soon'")])
def test_a_required_value_that_is_not_a_finite_number_is_named(run, column, value, shown):
    set_cell(run, "metrics.csv", 1, column, value)
    with refused(run, re.escape(f"metrics.csv column '{column}' row 2 is {shown}; expected a finite number")):
        validate_run(run)


def test_frames_must_strictly_increase(moiim):
    frames = pd.read_csv(moiim / "metrics.csv")["frames"]
    edit_csv(moiim, "metrics.csv", lambda table: table.assign(frames=[*frames[:-1], frames.iloc[-2]]))
    with refused(moiim, re.escape(f"metrics.csv column 'frames' row 3 is {frames.iloc[-2]} after {frames.iloc[-2]}; "
                                  "expected strictly increasing frames")):
        validate_run(moiim)


@pytest.mark.parametrize("column, row, value, message", [
    ("frames", 0, 1000.5, "is 1000.5; expected an integer >= 1"),
    ("wall_seconds", 2, 0.0, "is 0 after "),
    ("best_refined_fraction", 0, 1.5, "is 1.5; expected a value in [0, 1]"),
    ("mu_rover", 1, -0.1, "is -0.1; expected a value in [0, 1]")])
def test_metrics_values_out_of_their_range_are_named(moiim, column, row, value, message):
    set_cell(moiim, "metrics.csv", row, column, value)
    with refused(moiim, re.escape(f"metrics.csv column '{column}' row {row + 1} {message}")):
        validate_run(moiim)


def test_frames_past_the_budget_are_refused_but_the_last_generation_may_pass_it(moiim, baseline):
    frames = pd.read_csv(moiim / "metrics.csv")["frames"].tolist()  # 1000, 3200, 5400: 5000 asked
    edit_config(moiim, total_frames=frames[-2] + 1)
    validate_run(moiim)
    edit_config(moiim, total_frames=frames[1])
    with refused(moiim, re.escape(f"metrics.csv column 'frames' row 2 is {frames[1]} of a budget of {frames[1]}, and "
                                  f"the run went on for 1 more row(s) to {frames[2]} frames")):
        validate_run(moiim)
    edit_config(baseline, total_frames=3200)  # the budget is the config's
    with refused(baseline, re.escape("metrics.csv column 'frames' row 1 is 3200 of a budget of 3200")):
        validate_run(baseline)


# -- pareto_front.csv and pareto_teams.pt ------------------------------------------------------------------------
def bounds_of(run):
    values = json.loads((run / "config.json").read_text())
    env = make_config(values["env_preset"], layout_seed=values["seed"], **values["env_overrides"])
    return fitness_bounds(layout_for_seed(env), env)


def test_a_dominated_point_is_named_with_the_row_that_dominates_it(baseline):
    front = pd.read_csv(baseline / "pareto_front.csv")
    first = front.iloc[0]
    worse = first.copy()
    worse[["phi0_norm", "phi1_norm"]] = first[["phi0_norm", "phi1_norm"]].to_numpy() / 2
    worse[["phi0", "phi1"]] = worse[["phi0_norm", "phi1_norm"]].to_numpy() * bounds_of(baseline)
    pd.concat([front, worse.to_frame().T]).to_csv(baseline / "pareto_front.csv", index=False)
    with refused(baseline, re.escape(f"pareto_front.csv row {len(front) + 1} (phi0_norm ") + ".* is dominated by "
                           "row 1 "):
        validate_run(baseline)


def test_a_point_twice_is_refused(baseline):
    front = pd.read_csv(baseline / "pareto_front.csv")
    pd.concat([front, front.iloc[[0]]]).to_csv(baseline / "pareto_front.csv", index=False)
    with refused(baseline, re.escape(f"pareto_front.csv row {len(front) + 1} (phi0_norm ") + ".* repeats row 1; "
                           "expected one team per distinct point"):
        validate_run(baseline)


def test_a_normalised_objective_out_of_0_1_is_refused(run):
    set_cell(run, "pareto_front.csv", 0, "phi1_norm", 1.5)
    with refused(run, re.escape("pareto_front.csv column 'phi1_norm' row 1 is 1.5; expected a value in [0, 1]")):
        validate_run(run)


def test_a_normalised_objective_must_be_the_raw_one_over_the_layouts_bound(baseline):
    set_cell(baseline, "pareto_front.csv", 0, "phi0", 2 * pd.read_csv(baseline / "pareto_front.csv")["phi0"][0])
    with refused(baseline, re.escape("pareto_front.csv column 'phi0_norm' row 1 is ") + ".* over the bound "):
        validate_run(baseline)


def test_the_front_has_its_columns_and_whole_teams(baseline):
    set_cell(baseline, "pareto_front.csv", 0, "n_rover", 7)  # c1's teams are 2 + 2 + 2
    with refused(baseline, re.escape("pareto_front.csv row 1 has a team of 11 agents")):
        validate_run(baseline)
    edit_csv(baseline, "pareto_front.csv", lambda table: table.drop(columns="refined_fraction"))
    with refused(baseline, re.escape("pareto_front.csv has no column(s) refined_fraction")):
        validate_run(baseline)


def test_pareto_teams_must_be_the_fronts_teams_and_the_best_team(run):
    teams = torch.load(run / "pareto_teams.pt", weights_only=True)
    n, size, dim = teams["vectors"].shape
    torch.save({**teams, "vectors": teams["vectors"][:, :, :-1]}, run / "pareto_teams.pt")
    with refused(run, re.escape(f"pareto_teams.pt has shapes {{'classes': ({n}, {size}), 'vectors': ({n}, {size}, "
                                f"{dim - 1}), 'best_classes': ({size},), 'best_vectors': ({size}, {dim})}}; expected "
                                f"a dict of tensors 'classes' ({n}, {size}) and 'vectors' ({n}, {size}, {dim})")):
        validate_run(run)
    del teams["best_vectors"]
    torch.save(teams, run / "pareto_teams.pt")
    with refused(run, re.escape("pareto_teams.pt holds a dict of ['best_classes', 'classes'")):
        validate_run(run)


# -- pickles and other binaries ---------------------------------------------------------------------------------
@pytest.mark.parametrize("name", [name for name in REQUIRED_FILES if not name.endswith(".pt")])
def test_a_pickle_where_text_belongs_is_named_a_pickle(baseline, name):
    (baseline / name).write_bytes(pickle.dumps(pd.read_csv(baseline / "metrics.csv")))
    with refused(baseline, re.escape(f"{name} is a pickle (it starts with the pickle protocol byte 0x80), which is "
                                     "never unpickled")):
        validate_run(baseline)


def test_a_binary_where_text_belongs_is_not_utf8(baseline):
    (baseline / "metrics.csv").write_bytes(b"frames\n\xff\xfe\n")
    with refused(baseline, re.escape("metrics.csv is not UTF-8 text (byte 7 is 0xff)")):
        validate_run(baseline)


class Trap:
    """Creates ``marker`` when unpickled."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return open, (self.marker, "w")


@pytest.mark.filterwarnings("ignore:Detected pickle protocol")  # torch's, on the trap that it refuses to load
@pytest.mark.parametrize("name", REQUIRED_FILES)
@pytest.mark.parametrize("how", ["protocol 0", "highest protocol", "torch.save"])
def test_validate_run_never_unpickles(baseline, tmp_path, name, how):
    marker = tmp_path / "unpickled"
    trap = Trap(marker)
    if how == "torch.save":
        torch.save(trap, baseline / name)
    else:
        protocol = 0 if how == "protocol 0" else pickle.HIGHEST_PROTOCOL
        (baseline / name).write_bytes(pickle.dumps(trap, protocol=protocol))
    with pytest.raises(SubmissionError, match=re.escape(f"{baseline}: {name} ")):
        validate_run(baseline)
    assert not marker.exists()
