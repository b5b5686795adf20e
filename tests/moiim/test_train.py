"""The MOI-IM loop on the real engine: seeded bit-identity, resume after a SIGKILL, the run directory."""

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch

from moiim.autoencoder import AutoencoderConfig
from moiim.ddpg import DDPGConfig
from moiim.novelty_es import ESConfig
from moiim.run.directory import config_json
from moiim.run.loop import train
from moiim.run.storage import load_checkpoint, write_json_atomic
from moiim.train import MOIIM

ROOT = Path(__file__).resolve().parents[2]
TINY = dict(population_size=4, n_elites=1, migration_period=2, buffer_capacity=64, ae_train_steps=5,
            es=ESConfig(population=2), ddpg=DDPGConfig(batch_size=32), ddpg_steps_per_generation=2,
            autoencoder=AutoencoderConfig(batch_size=32), checkpoint_every=1)
FRAMES_PER_GENERATION = 4 * 50 + 3 * 2 * 50  # mainland + one ES step of Z = 2 on each island


def tiny_config(**changes):
    from moiim.config import TrainConfig

    return TrainConfig(**{**TINY, "total_frames": 12 * FRAMES_PER_GENERATION, **changes})


def comparable(metrics: pd.DataFrame) -> pd.DataFrame:
    return metrics.drop(columns=["wall_seconds"])


def test_same_seed_same_run_bit_for_bit(tmp_path):
    a = train(MOIIM, tiny_config(total_frames=5 * FRAMES_PER_GENERATION), tmp_path / "a", progress=False)
    b = train(MOIIM, tiny_config(total_frames=5 * FRAMES_PER_GENERATION), tmp_path / "b", progress=False)
    pd.testing.assert_frame_equal(comparable(a), comparable(b))
    pa, pb = (load_checkpoint(tmp_path / name / "checkpoint.pt")["learner"] for name in "ab")
    assert torch.equal(pa["registry"]["storage"], pb["registry"]["storage"])
    assert (tmp_path / "a" / "lineage.csv").read_bytes() == (tmp_path / "b" / "lineage.csv").read_bytes()
    c = train(MOIIM, tiny_config(total_frames=5 * FRAMES_PER_GENERATION, seed=1), tmp_path / "c", progress=False)
    assert not torch.equal(pa["registry"]["storage"][:10],
                           load_checkpoint(tmp_path / "c" / "checkpoint.pt")["learner"]["registry"]["storage"][:10])
    assert len(c) == len(a)


def test_progress_bonus_changes_the_mainlands_selection_only(tmp_path):
    plain = train(MOIIM, tiny_config(total_frames=5 * FRAMES_PER_GENERATION, init_scale=10.0), tmp_path / "a",
                  progress=False)
    shaped = train(MOIIM, tiny_config(total_frames=5 * FRAMES_PER_GENERATION, init_scale=10.0, progress_bonus=0.01),
                   tmp_path / "b", progress=False)
    first_play = ["frames", "best_refined_fraction", "mean_refined_fraction", "hypervolume"]
    pd.testing.assert_frame_equal(plain[first_play].iloc[:1], shaped[first_play].iloc[:1])  # same first teams
    assert not comparable(plain).equals(comparable(shaped))  # then other teams survive
    assert set(shaped["best_refined_fraction"]) <= {k / 16 for k in range(17)}  # still Phi's refined fraction


def test_immigrants_are_fresh_random_teams_at_the_end_of_every_generation():
    run = MOIIM(tiny_config(immigrants=2))
    run.start()
    for _ in range(3):
        plans = run.plan_island_steps()
        run.mainland_generation(plans)
        run.island_steps(plans)
        lineage = run.registry.lineage().set_index("id")
        born = lineage.loc[run.teams.ids.reshape(-1)]
        newest = born[["origin", "generation"]].to_numpy().reshape(len(run.teams), -1, 2)
        assert (newest[-2:, :, 0] == "init").all() and (newest[-2:, :, 1] == run.generation - 1).all()
        assert not ((newest[:-2, :, 0] == "init") & (newest[:-2, :, 1] == run.generation - 1)).any()
    assert len(run.teams) == 4


def test_a_preset_composition_holds_in_every_team_through_migrations_and_immigrants():
    config = tiny_config(immigrants=1, composition="preset")
    run = MOIIM(config)
    run.start()
    preset = np.asarray(run.layout.agent_classes)
    assert len(np.unique(preset)) == 3
    assert (run.teams.classes == preset).all()
    migrations = 0
    for _ in range(4):
        plans = run.plan_island_steps()
        generation = run.mainland_generation(plans)
        assert (run.teams.classes == preset).all()  # children and immigrants
        run.island_steps(plans)
        if (run.generation - 1) % config.migration_period == 0:
            run.end_period(generation)
            migrations += 1
            assert (run.teams.classes == preset).all()  # migrants
    assert migrations == 2


def test_frames_count_every_environment_step(tmp_path):
    metrics = train(MOIIM, tiny_config(total_frames=4 * FRAMES_PER_GENERATION), tmp_path, progress=False)
    frames = metrics["frames"].to_numpy()
    # Generation 0 is one mainland generation; then each generation adds the mainland and the ES rollouts, and
    # every second one (a migration) also two describing episodes per island.
    assert frames[0] == 4 * 50
    steps = np.diff(frames)
    migration = (metrics["generation"].to_numpy()[1:] - 1) % 2 == 0
    assert np.all(steps[~migration] == FRAMES_PER_GENERATION)
    assert np.all(steps[migration] == FRAMES_PER_GENERATION + 3 * 2 * 50)


def test_run_directory_holds_every_output(tmp_path):
    train(MOIIM, tiny_config(total_frames=3 * FRAMES_PER_GENERATION), tmp_path, progress=False)
    for name in ("config.json", "metrics.csv", "pareto_front.csv", "pareto_teams.pt", "lineage.csv",
                 "checkpoint.pt", "training.png"):
        assert (tmp_path / name).stat().st_size > 0, name
    lineage = pd.read_csv(tmp_path / "lineage.csv")
    made = lineage[lineage["origin"] != "init"]
    assert set(made["origin"]) >= {"es", "ddpg"} and made["parents"].notna().any()
    teams = torch.load(tmp_path / "pareto_teams.pt", weights_only=True)
    front = pd.read_csv(tmp_path / "pareto_front.csv")
    assert teams["vectors"].shape[:2] == (len(front), 16)


def test_refuses_to_overwrite_or_resume_another_config(tmp_path):
    train(MOIIM, tiny_config(total_frames=2 * FRAMES_PER_GENERATION), tmp_path, progress=False)
    with pytest.raises(FileExistsError):
        train(MOIIM, tiny_config(total_frames=2 * FRAMES_PER_GENERATION), tmp_path, progress=False)
    with pytest.raises(ValueError, match="another config"):
        train(MOIIM, tiny_config(total_frames=2 * FRAMES_PER_GENERATION, seed=5), tmp_path, resume=True, progress=False)
    longer = train(MOIIM, tiny_config(total_frames=4 * FRAMES_PER_GENERATION), tmp_path, resume=True, progress=False)
    assert longer["frames"].iloc[-1] >= 4 * FRAMES_PER_GENERATION  # a finished run is extended
    (tmp_path / "pareto_front.csv").unlink()  # as if killed after the last checkpoint, before the final outputs
    train(MOIIM, tiny_config(total_frames=4 * FRAMES_PER_GENERATION), tmp_path, resume=True, progress=False)
    assert len(pd.read_csv(tmp_path / "pareto_front.csv")) >= 1


CLI_ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


def kill_after_rows(config, out: Path, rows: int, *flags: str) -> list[str]:
    """Start ``python -m moiim train --resume`` on ``config`` in ``out``, SIGKILL it once ``metrics.csv`` has
    ``rows`` rows; returns the command, to resume it with."""
    write_json_atomic(out / "config.json", config_json("moiim", config))
    command = [sys.executable, "-m", "moiim", "train", "--out", str(out), "--resume", "--quiet", *flags]
    process = subprocess.Popen(command, env=CLI_ENV, cwd=ROOT)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and process.poll() is None:
        if (out / "metrics.csv").exists() and len(pd.read_csv(out / "metrics.csv")) >= rows:
            break
        time.sleep(0.05)
    assert process.poll() is None, "the run ended before it could be killed"
    process.send_signal(signal.SIGKILL)
    process.wait()
    return command


def test_resume_after_sigkill_equals_an_uninterrupted_run(tmp_path):
    config = tiny_config(total_frames=30 * FRAMES_PER_GENERATION)
    reference = train(MOIIM, config, tmp_path / "reference", progress=False)

    killed = tmp_path / "killed"
    command = kill_after_rows(config, killed, 4)
    rows_at_kill = len(pd.read_csv(killed / "metrics.csv"))
    assert 4 <= rows_at_kill < len(reference)

    subprocess.run(command, env=CLI_ENV, cwd=ROOT, check=True, timeout=300)
    resumed = pd.read_csv(killed / "metrics.csv")
    pd.testing.assert_frame_equal(comparable(resumed), comparable(reference), check_dtype=False)
    assert (killed / "lineage.csv").read_bytes() == (tmp_path / "reference" / "lineage.csv").read_bytes()


def test_resume_refuses_a_checkpoint_of_another_format(tmp_path):
    from moiim.run.storage import save_checkpoint

    config = tiny_config(total_frames=2 * FRAMES_PER_GENERATION)
    train(MOIIM, config, tmp_path, progress=False)
    state = load_checkpoint(tmp_path / "checkpoint.pt")
    state["format"] = 4  # as written before the run layer held MOI-IM's state under "learner"
    save_checkpoint(tmp_path / "checkpoint.pt", state)
    with pytest.raises(ValueError, match="checkpoint format 4, this version of moiim reads format 5"):
        train(MOIIM, config.replace(total_frames=3 * FRAMES_PER_GENERATION), tmp_path, resume=True, progress=False)


def test_a_checkpoint_is_written_once_its_wall_time_period_has_passed(tmp_path):
    # Generation checkpoints never come in these runs; only the wall-time one can leave a checkpoint behind.
    config = tiny_config(total_frames=30 * FRAMES_PER_GENERATION, checkpoint_every=1000)
    kill_after_rows(config.replace(checkpoint_minutes=1e-6), tmp_path / "timed", 4)
    assert load_checkpoint(tmp_path / "timed" / "checkpoint.pt")["generation"] >= 3
    kill_after_rows(config.replace(checkpoint_minutes=0), tmp_path / "off", 4)
    assert not (tmp_path / "off" / "checkpoint.pt").exists()


def test_resume_says_where_it_starts_from(tmp_path, caplog):
    config = tiny_config(total_frames=2 * FRAMES_PER_GENERATION)
    with caplog.at_level("INFO", logger="moiim"):
        train(MOIIM, config, tmp_path, resume=True, progress=False)
    assert "no checkpoint" in caplog.text and "afresh" in caplog.text
    stored = load_checkpoint(tmp_path / "checkpoint.pt")
    caplog.clear()
    with caplog.at_level("INFO", logger="moiim"):
        train(MOIIM, config.replace(total_frames=3 * FRAMES_PER_GENERATION), tmp_path, resume=True, progress=False)
    assert f"from its checkpoint at generation {stored['generation']}, {stored['frames']} frames" in caplog.text


def test_resume_may_change_how_often_a_run_checkpoints(tmp_path):
    config = tiny_config(total_frames=2 * FRAMES_PER_GENERATION)
    train(MOIIM, config, tmp_path, progress=False)
    changed = config.replace(total_frames=3 * FRAMES_PER_GENERATION, checkpoint_every=7, checkpoint_minutes=0.5)
    train(MOIIM, changed, tmp_path, resume=True, progress=False)
    assert load_checkpoint(tmp_path / "checkpoint.pt")["config"]["checkpoint_every"] == 7


def test_cli_sets_the_checkpoint_period_and_says_a_run_ends_at_a_whole_generation(tmp_path, capsys):
    from moiim.__main__ import main

    write_json_atomic(tmp_path / "config.json", config_json("moiim", tiny_config()))
    assert main(["train", "--out", str(tmp_path), "--resume", "--frames", "500", "--checkpoint-every", "3",
                 "--checkpoint-minutes", "0", "--quiet"]) == 0
    stored = load_checkpoint(tmp_path / "checkpoint.pt")["config"]
    assert (stored["checkpoint_every"], stored["checkpoint_minutes"]) == (3, 0)
    summary = re.search(r"(\d+) frames \(asked 500: a run ends at a whole generation\)", capsys.readouterr().out)
    assert summary and int(summary.group(1)) > 500
    with pytest.raises(SystemExit) as stop:
        main(["train", "--out", str(tmp_path / "bad"), "--checkpoint-minutes", "-1"])
    assert stop.value.code == 2 and "checkpoint_minutes" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["train", "--help"])
    assert "a run ends at the end of the generation that reaches them" in " ".join(capsys.readouterr().out.split())


def test_cli_resume_refuses_flags_that_contradict_the_stored_config(tmp_path, capsys):
    from moiim.__main__ import main

    write_json_atomic(tmp_path / "config.json", config_json("moiim", tiny_config(seed=2)))
    with pytest.raises(SystemExit) as stop:
        main(["train", "--out", str(tmp_path), "--resume", "--seed", "3"])
    assert stop.value.code == 2 and "--seed" in capsys.readouterr().err


def test_cli_env_overrides_are_parsed_validated_and_kept_on_resume(tmp_path, capsys):
    from moiim.__main__ import main
    from moiim.run.cli import parse_env_override

    assert parse_env_override("presence_only=true") == ("presence_only", True)
    assert parse_env_override("work_threshold=0.5") == ("work_threshold", 0.5)
    assert parse_env_override("render_mode=rgb_array") == ("render_mode", "rgb_array")
    for bad, words in ((["--env", "no_such_field=1"], "no_such_field"), (["--env", "presence_only"], "FIELD=VALUE")):
        with pytest.raises(SystemExit) as stop:
            main(["train", "--out", str(tmp_path / "new"), *bad])
        assert stop.value.code == 2 and words in capsys.readouterr().err
    write_json_atomic(tmp_path / "config.json",
                      config_json("moiim", tiny_config(env_overrides=(("presence_only", True),))))
    with pytest.raises(SystemExit) as stop:
        main(["train", "--out", str(tmp_path), "--resume", "--env", "presence_only=false"])
    assert stop.value.code == 2 and "--env" in capsys.readouterr().err
    # the same overrides, written as JSON (a list for a tuple field), are not a conflict
    same = tmp_path / "same"
    composition = tiny_config(env_overrides=(("composition", (6, 5, 5)),))
    write_json_atomic(same / "config.json", config_json("moiim", composition))
    assert main(["train", "--out", str(same), "--resume", "--env", "composition=[6,5,5]", "--frames", "200",
                 "--quiet"]) == 0


def test_cli_set_overrides_a_config_field_refuses_the_others_and_is_kept_on_resume(tmp_path, capsys):
    from moiim.__main__ import main
    from moiim.train import load_config

    for bad, words in ((["--set", "no_such_field=1"], "TrainConfig has no such field; fields: population_size"),
                       (["--set", "seed=3"], "--set seed: use --seed"),
                       (["--set", "es=3"], "a nested config (ESConfig)"),
                       (["--set", "progress_bonus=-1"], "progress_bonus=-1 is invalid"),
                       (["--set", "ddpg.no_such=1"], "not a field of DDPGConfig; allowed: gamma"),
                       (["--set", "nope.gamma=1"], "'nope' is not a nested config"),
                       (["--set", "ddpg.action_l2=-1"], "DDPGConfig.action_l2=-1")):
        with pytest.raises(SystemExit) as stop:
            main(["train", "--out", str(tmp_path / "new"), *bad])
        assert stop.value.code == 2 and words in capsys.readouterr().err
    run = tmp_path / "run"
    args = ["train", "--preset", "paper-c1", "--set", "progress_bonus=0.01", "--set", "population_size=4",
            "--set", "n_elites=1", "--set", "ddpg.action_l2=0.5", "--set", "ddpg.gamma=0.9", "--out", str(run),
            "--frames", "200", "--quiet"]
    assert main(args) == 0
    config = load_config(run)
    assert (config.progress_bonus, config.population_size, config.env_preset) == (0.01, 4, "c1")
    assert config.ddpg == DDPGConfig(action_l2=0.5, gamma=0.9)  # the nested fields set, the others kept
    assert main([*args, "--resume", "--frames", "400"]) == 0  # the same --set is no conflict
    with pytest.raises(SystemExit) as stop:
        main(["train", "--out", str(run), "--resume", "--set", "progress_bonus=0.02"])
    assert stop.value.code == 2 and "--set" in capsys.readouterr().err


def _assert_shared(teams):
    for ids, classes in zip(teams.ids, teams.classes):
        for c in np.unique(classes):
            assert len(np.unique(ids[classes == c])) == 1, (ids, classes)


def test_shared_class_policies_stay_shared_through_generations_migrations_and_the_islands(tmp_path):
    config = tiny_config(shared_class_policy=True, crossover="team")
    run = MOIIM(config)
    run.start()
    _assert_shared(run.teams)
    for _ in range(5):
        plans = run.plan_island_steps()
        generation = run.mainland_generation(plans)
        _assert_shared(run.teams)
        run.island_steps(plans)
        if (run.generation - 1) % config.migration_period == 0:
            run.end_period(generation)
            _assert_shared(run.teams)
        for island in run.islands:  # ES perturbations replace the parent in every slot it plays
            classes, vectors, slots = island.es_team
            assert (classes[slots] == island.cls).all() and len(slots) == (classes == island.cls).sum()
    assert not run.registry.lineage()["origin"].str.startswith("crossover").any()  # team crossover splices nothing
    # and a stopped shared run resumes exactly
    whole = train(MOIIM, config.replace(total_frames=6 * FRAMES_PER_GENERATION), tmp_path / "whole", progress=False)
    train(MOIIM, config.replace(total_frames=6 * FRAMES_PER_GENERATION), tmp_path / "cut", progress=False,
          max_generations=3)
    resumed = train(MOIIM, config.replace(total_frames=6 * FRAMES_PER_GENERATION), tmp_path / "cut", resume=True,
                    progress=False)
    pd.testing.assert_frame_equal(comparable(whole), comparable(resumed))
