"""baselines.marl: BenchMARL's IPPO and MAPPO as learners of the run layer: their deterministic actors are the spec 2
actor, a tiny seeded run writes a run directory the leaderboard validates, and a killed run resumes bit for bit."""

import copy
import os
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch

pytest.importorskip("benchmarl", reason="the marl extra (pip install -e '.[marl]')")

from baselines.learners import LEARNERS  # noqa: E402
from baselines.marl import (MAX_LOG_RATIO, MAPPOLearner, _load_update_state, _update_state,  # noqa: E402
                            actor_vectors, learner_of_run, nonfinite_networks)
from leaderboard.validate import validate_run  # noqa: E402
from moiim.policy import PolicyStack  # noqa: E402
from moiim.run.directory import METRIC_COLUMNS, config_json  # noqa: E402
from moiim.run.loop import train  # noqa: E402
from moiim.run.storage import write_json_atomic  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
CLI_ENV = {**os.environ, "PYTHONPATH": str(ROOT)}
TINY = dict(n_envs=4, weights=((0.5, 0.5), (1.0, 0.0)), checkpoint_every=1)
GENERATION = 2 * (4 + 1) * 50  # two weights, 4 training episodes and one evaluation episode each


def tiny(name, **changes):
    return LEARNERS[name].preset("c1", **{**TINY, **changes})


@pytest.mark.parametrize("name", ["ippo", "mappo"])
def test_the_deterministic_actor_is_benchmarls_policy_mean_through_tanh(name):
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    learner = LEARNERS[name].learner(tiny(name, total_frames=GENERATION))
    experiment = learner.experiments[0]
    observation = experiment.test_env.reset()
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        acted = experiment.policy(observation.clone())
    for group, vector in actor_vectors(experiment).items():
        obs = observation[group, "observation"]  # (episodes, agents, 20)
        ours = PolicyStack.from_vectors(vector[None])(obs.reshape(1, -1, 20)).reshape(acted[group, "action"].shape)
        np.testing.assert_allclose(ours.numpy(), acted[group, "action"].numpy(), atol=1e-5)


@pytest.mark.parametrize("name", ["ippo", "mappo"])
def test_a_tiny_run_writes_a_run_directory_that_the_leaderboard_validates(tmp_path, name):
    metrics = train(LEARNERS[name].learner, tiny(name, total_frames=2 * GENERATION), tmp_path, progress=False)
    assert metrics["frames"].tolist() == [GENERATION, 2 * GENERATION]
    assert tuple(metrics.columns[:len(METRIC_COLUMNS)]) == METRIC_COLUMNS
    assert {"refined_w0", "return_w0", "refined_w1", "return_w1"} <= set(metrics.columns)
    validated = validate_run(tmp_path)
    assert (validated.algorithm, validated.env_preset, validated.frames) == (name, "c1", 2 * GENERATION)
    teams = torch.load(tmp_path / "pareto_teams.pt", weights_only=True)
    front = pd.read_csv(tmp_path / "pareto_front.csv")
    assert teams["vectors"].shape[:2] == (len(front), 6)
    # every slot of a class plays that class's one policy
    for vectors, classes in zip(teams["vectors"], teams["classes"]):
        for c in range(3):
            rows = vectors[classes == c]
            assert (rows == rows[0]).all()
    assert not list(tmp_path.glob("*.pkl")) and not (tmp_path / "benchmarl").exists()


def test_a_killed_run_resumes_to_the_uninterrupted_runs_files(tmp_path):
    config = tiny("ippo", total_frames=12 * GENERATION)
    reference = train(LEARNERS["ippo"].learner, config, tmp_path / "reference", progress=False)
    killed = tmp_path / "killed"
    write_json_atomic(killed / "config.json", config_json("ippo", config))
    command = [sys.executable, "-m", "baselines", "train", "ippo", "--out", str(killed), "--resume", "--quiet"]
    process = subprocess.Popen(command, env=CLI_ENV, cwd=ROOT)
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and process.poll() is None:
        if (killed / "metrics.csv").exists() and len(pd.read_csv(killed / "metrics.csv")) >= 3:
            break
        time.sleep(0.05)
    assert process.poll() is None, "the run ended before it could be killed"
    process.send_signal(signal.SIGKILL)
    process.wait()
    assert len(pd.read_csv(killed / "metrics.csv")) < len(reference)
    subprocess.run(command, env=CLI_ENV, cwd=ROOT, check=True, timeout=600, capture_output=True)
    resumed = pd.read_csv(killed / "metrics.csv")
    pd.testing.assert_frame_equal(resumed.drop(columns="wall_seconds"), reference.drop(columns="wall_seconds"),
                                  check_dtype=False)
    assert (killed / "pareto_front.csv").read_bytes() == (tmp_path / "reference" / "pareto_front.csv").read_bytes()


def test_the_ladder_as_a_curriculum_starts_from_the_lower_rungs_networks_and_frames(tmp_path):
    from leaderboard.sweep import DONE, RunSpec
    from moiim.run.storage import load_checkpoint, write_json_atomic as write

    c1 = tmp_path / "c1" / "ippo" / "seed0"
    train(LEARNERS["ippo"].learner, tiny("ippo", total_frames=GENERATION), c1, progress=False)
    spec = RunSpec("ippo-curriculum", "c3", 0, 3 * GENERATION)
    with pytest.raises(ValueError, match="starts from ippo's run on c1, which has not finished"):
        spec.config(tmp_path)
    write(c1 / DONE, {"frames_asked": GENERATION, "frames": GENERATION})
    config = spec.config(tmp_path).replace(**TINY)
    assert config.init_from == str(c1) and config.env_preset == "c3"
    settings = dict(entropy_coef=0.0, clip_epsilon=0.3, gamma=0.9, gae_lambda=0.8)  # none of them the c1 run's
    learner = LEARNERS["ippo-curriculum"].learner(config.replace(**settings))
    assert learner.frames == GENERATION  # the c1 run's frames count
    for loss in (loss for experiment in learner.experiments for loss in experiment.losses.values()):
        buffers = {key: float(value) for key, value in loss.state_dict().items()
                   if torch.is_tensor(value) and value.ndim == 0}
        assert buffers == pytest.approx({"entropy_coeff": 0.0, "clip_epsilon": 0.3, "critic_coeff": 1.0,
                                         "_value_estimator.gamma": 0.9, "_value_estimator.lmbda": 0.8})
    earlier = LEARNERS["ippo"].learner(tiny("ippo", total_frames=GENERATION))
    earlier.load_state_dict(load_checkpoint(c1 / "checkpoint.pt")["learner"])
    for new, old in zip(learner.experiments, earlier.experiments):
        a, b = actor_vectors(new), actor_vectors(old)
        assert all(torch.equal(a[group], b[group]) for group in a)  # every class's policy, from 2 agents to 5 or 6
    with pytest.raises(ValueError, match="holds a run of ippo with weights"):
        LEARNERS["ippo"].learner(config.replace(weights=((1.0, 0.0),)))


def test_learner_of_run_builds_the_runs_learner_from_its_config(tmp_path):
    config = tiny("mappo", total_frames=GENERATION, init_from="elsewhere")
    write_json_atomic(tmp_path / "config.json", config_json("mappo", config))
    learner = learner_of_run(tmp_path, init_from="")
    assert type(learner) is MAPPOLearner and learner.config == config.replace(init_from="")
    write_json_atomic(tmp_path / "config.json", {**config_json("mappo", config), "algorithm": "nsga2"})
    with pytest.raises(ValueError, match="a run of nsga2; expected one of ippo, mappo"):
        learner_of_run(tmp_path)


def test_normalize_advantage_changes_the_update_and_only_the_update():
    plain = LEARNERS["ippo"].learner(tiny("ippo", total_frames=GENERATION))
    before = actor_vectors(plain.experiments[0])
    plain.step()
    normalised = LEARNERS["ippo"].learner(tiny("ippo", total_frames=GENERATION, normalize_advantage=True))
    assert all(torch.equal(before[g], v) for g, v in actor_vectors(normalised.experiments[0]).items())
    assert {loss.normalize_advantage for e in normalised.experiments for loss in e.losses.values()} == {True}
    normalised.step()
    after, other = actor_vectors(plain.experiments[0]), actor_vectors(normalised.experiments[0])
    assert all(not torch.equal(before[g], after[g]) and not torch.equal(after[g], other[g]) for g in after)


def test_an_update_that_leaves_nonfinite_parameters_stops_the_run_naming_the_networks_and_the_remedies():
    # Adam steps each parameter by about lr: at 1e30 the next forward pass overflows float32 and the update is NaN
    learner = LEARNERS["ippo"].learner(tiny("ippo", total_frames=GENERATION, lr=1e30))
    assert nonfinite_networks(learner.experiments[0]) == []
    with pytest.raises(FloatingPointError, match=r"generation 1 left non-finite parameters in rover actor.*"
                                                 r"weights \(0\.5, 0\.5\).*entropy_coef"):
        learner.step()


def _group_batch(learner, group, stored_log_prob=None):
    """One iteration's processed batch of ``group`` from the learner's first experiment, optionally with the first
    frame's actions stored at ``stored_log_prob`` (as a saturated tanh stores them: far in the Gaussian's tail)."""
    experiment = learner.experiments[0]
    batch = next(learner._batches[0]).detach().exclude(*experiment._get_excluded_keys(group))
    batch = experiment.algorithm.process_batch(group, batch).reshape(-1)
    if stored_log_prob is not None:
        batch[group, "log_prob"][0] = stored_log_prob
    return batch


def test_the_ppo_loss_is_torchrls_bit_for_bit_and_capped_only_when_asked():
    from torchrl.objectives import ClipPPOLoss

    learner = LEARNERS["ippo"].learner(tiny("ippo", total_frames=GENERATION))
    ours = learner.experiments[0].losses["rover"]
    theirs = copy.deepcopy(ours)
    theirs.__class__ = ClipPPOLoss

    def objective_and_gradients(loss, data):
        loss.zero_grad()
        objective = loss(data.clone())["loss_objective"]
        objective.backward()
        return objective.detach(), [p.grad.clone() for p in loss.actor_network_params.values(True, True)]

    def finite(objective, gradients):
        return bool(torch.isfinite(objective) and all(torch.isfinite(g).all() for g in gradients))

    ordinary, tail = _group_batch(learner, "rover"), _group_batch(learner, "rover", stored_log_prob=-1e4)
    for batch in (ordinary, tail):
        (a, a_gradients), (b, b_gradients) = (objective_and_gradients(loss, batch) for loss in (ours, theirs))
        assert a.equal(b) or not (torch.isfinite(a) or torch.isfinite(b))
        assert all(torch.equal(x, y) or not finite(a, a_gradients) for x, y in zip(a_gradients, b_gradients))
    assert finite(*objective_and_gradients(ours, ordinary))
    # an action stored at log-probability -1e4: one update moves the ratio past float32, unless capped
    assert not finite(*objective_and_gradients(theirs, tail))
    ours.max_log_ratio = MAX_LOG_RATIO
    assert finite(*objective_and_gradients(ours, tail))


def test_an_update_that_turns_nonfinite_is_redone_with_the_ratio_capped_and_a_finite_one_is_left_alone():
    learner = LEARNERS["ippo"].learner(tiny("ippo", total_frames=GENERATION))
    experiment = learner.experiments[0]
    buffer = experiment.replay_buffers["rover"]
    for stored_log_prob, redone in ((None, False), (-1e4, True)):
        buffer.extend(_group_batch(learner, "rover", stored_log_prob))
        before = _update_state(experiment, "rover")
        learner._ppo_passes(experiment, "rover")  # TorchRL's update as it is
        plain = _update_state(experiment, "rover")
        assert bool(nonfinite_networks(experiment, ["rover"])) == redone
        _load_update_state(experiment, "rover", before)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            assert learner._update(experiment, "rover") == redone
        assert nonfinite_networks(experiment) == []
        assert experiment.losses["rover"].max_log_ratio == float("inf")
        assert [str(w.message) for w in caught if w.category is RuntimeWarning] == (
            ["ippo: generation 1, weights (0.5, 0.5), rover's update left non-finite parameters; redone with PPO's "
             "log-ratio capped at 20"]
            if redone else [])
        if not redone:  # left alone: the same networks, optimizer states and generator as TorchRL's update gives
            after = _update_state(experiment, "rover")
            assert all(torch.equal(a, plain["loss"][k]) if torch.is_tensor(a) else a == plain["loss"][k]
                       for k, a in after["loss"].items())
            assert torch.equal(after["torch_rng"], plain["torch_rng"])
