"""IPPO and MAPPO from BenchMARL (spec 4.5): deep multi-agent RL with one policy network per class, on the batched
engine, across the objectives (needs the ``marl`` extra: BenchMARL and TorchRL).

A run is a sweep of weight vectors ``w`` over the normalised objectives (``MARLConfig.weights``, five by default,
as MOMAland's MOMAPPO sweeps them): for each, one BenchMARL ``Experiment`` (``IppoConfig`` or ``MappoConfig``, its
``benchmarl.algorithms`` defaults but where a field of ``MARLConfig`` says otherwise) learns on
``mining_env.torchrl_env.MiningTorchRLEnv``, whose team reward per step is ``w . dPhi_norm`` (plus
``utility_coef`` times each agent's class utility, off by default). Every class is one BenchMARL group whose agents
share one policy (``share_policy_params``) and one critic; MAPPO's critic reads the global state (every agent's
and ore's position, the ores' stages, the step), IPPO's each agent's observation.

One generation (a ``metrics.csv`` row) is one BenchMARL iteration of every weight's experiment in turn: collect
``n_envs`` whole episodes with the stochastic policies, then ``ppo_epochs`` passes of PPO over them in
``minibatches`` minibatches per class, as BenchMARL's own loop does (``Experiment._collection_loop``, whose body
this module runs one iteration at a time so that the run layer can checkpoint between them; a class's update that
leaves non-finite parameters is redone with PPO's log-ratio capped, ``MAX_LOG_RATIO``). Then each weight's
deterministic team (every agent plays ``tanh`` of its policy's mean: the spec 2 actor, 20 -> 64 -> 64 -> 64 -> 3,
ReLU, whose weights ``actor_vectors`` reads out of BenchMARL's network) plays one episode on the run's layout
through ``moiim.evaluation.TeamEvaluator``; the front is the non-dominated set of every team so evaluated, with
their weights, so that a leaderboard can replay it.

Frames: every env step of every weight's experiment (``n_envs * T`` per weight and generation) and of the
evaluation episodes (``T`` per weight and generation): a run of 1.5 M frames with five weights gives each about
300 k.

Randomness: each experiment is built under ``seed * 100 + its weight's index`` (BenchMARL seeds the global
generators), and every later draw (actions, minibatches) comes from the global generators, whose states a
checkpoint holds with every network, Adam state and minibatch sampler: a resumed run continues bit for bit. Each iteration collects
whole episodes, so a checkpoint falls between episodes and a resumed collector starts from a reset.
"""

from __future__ import annotations

import copy
import functools
import logging
import math
import random
import tempfile
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
import torch
from torch import nn

from mining_env.config import CLASS_NAMES, layout_for_seed
from moiim.evaluation import TeamEvaluator
from moiim.policy import HIDDEN_SIZES, n_parameters
from moiim.run.config import RunConfig, check_number, check_probability
from moiim.run.fronts import RunningFront
from moiim.validation import check, is_int

WEIGHTS = ((1.0, 0.0), (0.75, 0.25), (0.5, 0.5), (0.25, 0.75), (0.0, 1.0))
"""The default sweep of weights over the normalised objectives ``(phi_0, phi_1)``."""


@dataclass(frozen=True)
class MARLConfig(RunConfig):
    """A run of IPPO or MAPPO over a sweep of weights (spec 4.5). Two runs with equal configs write equal files."""

    weights: tuple[tuple[float, float], ...] = WEIGHTS
    """The weight vectors over the normalised objectives, one experiment each; the reward is ``w . dPhi_norm``."""
    utility_coef: float = 0.0
    """Weight of each agent's class utility (eq. 9) added to its reward: a shaping term, off by default. [A]"""
    n_envs: int = 128
    """Episodes collected per iteration of each weight's experiment (``on_policy_n_envs_per_worker``). [A]"""
    ppo_epochs: int = 4
    """Passes of PPO over each iteration's episodes (``on_policy_n_minibatch_iters``). [A]"""
    minibatches: int = 4
    """Minibatches per pass (``on_policy_minibatch_size`` is the iteration's frames over this). [A]"""
    lr: float = 3e-4
    """Adam's step size (BenchMARL's default, 5e-5, learns nothing here in 1.5 M frames). [A]"""
    gamma: float = 0.99
    """Discount (BenchMARL's default)."""
    gae_lambda: float = 0.9
    """GAE's lambda (BenchMARL's default)."""
    clip_epsilon: float = 0.2
    """PPO's clipping (BenchMARL's default)."""
    entropy_coef: float = 0.001
    """Entropy bonus. BenchMARL's default, 0, lets the policies' spread collapse early: with one weight on
    ``c1-wholemap`` (1.5 M frames) IPPO refines 62.5 % of layouts 0 and 1 at 0, 87.5 and 75 % at 0.001, 37.5 % of
    layout 0 at 0.01 (docs/findings.md). The bonus also holds back a saturating ``tanh`` (a TanhNormal's entropy
    falls as its mean before ``tanh`` grows), whose actions are stored far in the Gaussian's tail
    (``MAX_LOG_RATIO``). [A]"""
    normalize_advantage: bool = False
    """Standardise each minibatch's advantages over all its agent-steps of the class (whose agents share one
    policy), as CleanRL's and SB3's PPO do (``ClipPPOLoss``'s option, which BenchMARL's IPPO and MAPPO leave off:
    the default keeps BenchMARL's algorithm as it is: on ``c1-wholemap`` layout 0 it refines 62.5 % at entropy 0,
    as without it, and 50 % at 0.001). [A]"""
    max_grad_norm: float = 0.5
    """Gradients are clipped to this norm (``clip_grad_val``; BenchMARL's default, 5, let the policy's weights
    reach NaN within 1 M frames on ``c1-wholemap`` at this ``lr``; 0.5 is CleanRL's and SB3's PPO default). [A]"""
    critic_hidden: tuple[int, ...] = (64, 64, 64)
    """The critic MLP's hidden widths (ReLU), one per class. [A]"""
    init_from: str = ""
    """The ladder as a curriculum: a run directory of the same algorithm and weights on another rung, whose final
    networks start this run's, class group by class group (the policies always; the critics where their input has
    this run's size: IPPO's always, MAPPO's on a rung of the same team and ore counts); this run's frames start at
    that run's, so that its budget counts both. ``""``: from scratch. [A]"""

    def __post_init__(self) -> None:
        super().__post_init__()
        owner = type(self).__name__
        try:
            weights = tuple((float(a), float(b)) for a, b in self.weights)
        except (TypeError, ValueError):
            weights = ()
        check(owner, "weights", self.weights, len(weights) >= 1 and all(
            np.isfinite(w).all() and min(w) >= 0 and sum(w) > 0 for w in weights),
              "expected one or more pairs of weights >= 0 with a positive sum, e.g. ((0.5, 0.5),)")
        object.__setattr__(self, "weights", weights)
        for name in ("n_envs", "ppo_epochs", "minibatches"):
            value = getattr(self, name)
            check(owner, name, value, is_int(value) and value >= 1, "expected an integer >= 1")
        check(owner, "minibatches", self.minibatches, self.minibatches <= self.n_envs * self.env_config().max_steps,
              "expected at most one minibatch per frame of an iteration")
        check_number(owner, "lr", self.lr, 0.0)
        check_number(owner, "utility_coef", self.utility_coef, 0.0, strict=False)
        check_number(owner, "entropy_coef", self.entropy_coef, 0.0, strict=False)
        check(owner, "normalize_advantage", self.normalize_advantage, isinstance(self.normalize_advantage, bool),
              "expected true or false")
        check_number(owner, "clip_epsilon", self.clip_epsilon, 0.0)
        check_number(owner, "max_grad_norm", self.max_grad_norm, 0.0)
        check_probability(owner, "gamma", self.gamma)
        check_probability(owner, "gae_lambda", self.gae_lambda)
        hidden = tuple(self.critic_hidden)
        check(owner, "critic_hidden", self.critic_hidden, len(hidden) >= 1 and all(is_int(h) and h >= 1
                                                                                   for h in hidden),
              "expected one or more layer widths >= 1")
        object.__setattr__(self, "critic_hidden", hidden)

    @property
    def frames_per_generation(self) -> int:
        steps = self.env_config().max_steps
        return len(self.weights) * (self.n_envs + 1) * steps


def actor_vectors(experiment) -> dict[str, torch.Tensor]:
    """Per class group, the flat ``moiim.policy`` vector of the deterministic actor of its shared policy: the MLP's
    layers as they are, the last one's first half (the Gaussian's mean; ``tanh`` of it is BenchMARL's
    deterministic action)."""
    vectors = {}
    for group, loss in experiment.losses.items():
        params = loss.actor_network_params.flatten_keys()
        layers = sorted({key.rsplit(".", 1)[0] for key in params.keys()}, key=lambda k: int(k.rsplit(".", 1)[1]))
        parts = []
        for i, layer in enumerate(layers):
            weight, bias = params[f"{layer}.weight"].detach(), params[f"{layer}.bias"].detach()
            if i == len(layers) - 1:
                weight, bias = weight[:weight.shape[0] // 2], bias[:bias.shape[0] // 2]
            parts += [weight.reshape(-1), bias]
        vectors[group] = torch.cat(parts).to(torch.float32)
        if vectors[group].shape != (n_parameters(),):
            raise RuntimeError(f"BenchMARL's policy of {group} has {vectors[group].numel()} parameters; the "
                               f"actor of spec 2 has {n_parameters()}")
    return vectors


MAX_LOG_RATIO = 20.0
"""Where one class's PPO update of an iteration leaves non-finite parameters, it is redone from its start with PPO's
log-ratio ``log pi_new(a) - log pi_old(a)`` capped here (a ratio of about 4.9e8), so that a sample past the cap has
no gradient, as PPO's clipping takes it from a sample past ``1 + clip_epsilon`` with a positive advantage.

A TanhNormal whose mean before ``tanh`` has grown past what float32's ``tanh`` tells from the bound stores its action
at the bound, with a log-probability far in the Gaussian's tail (-1,843 and -306,620 were seen), and one update can
move it by tens or hundreds: TorchRL's clipped surrogate or its gradient overflows, the parameters turn NaN, and the
run would end there. Every update that stays finite is TorchRL's as it is, so a run that TorchRL finishes is
unchanged, bit for bit."""


@functools.cache
def _ratio_capped_loss():
    """TorchRL's ``ClipPPOLoss`` with a cap on its log-ratio, ``max_log_ratio`` (``inf``: TorchRL's loss)."""
    from torchrl.objectives import ClipPPOLoss

    class RatioCappedClipPPOLoss(ClipPPOLoss):
        max_log_ratio = math.inf

        def _log_weight(self, tensordict, adv_shape):
            log_weight, dist, kl_approx = super()._log_weight(tensordict, adv_shape)
            return log_weight.clamp(max=self.max_log_ratio), dist, kl_approx

    return ClipPPOLoss, RatioCappedClipPPOLoss


def _allow_ratio_cap(loss) -> None:
    """Make ``loss``, the ``ClipPPOLoss`` BenchMARL built, one whose log-ratio can be capped (no state is added)."""
    plain, capped = _ratio_capped_loss()
    if type(loss) is not plain:
        raise TypeError(f"BenchMARL's loss is a {type(loss).__name__}; expected TorchRL's ClipPPOLoss")
    loss.__class__ = capped


def _update_state(experiment, group: str) -> dict[str, Any]:
    """A copy of what one class's update changes: its networks, its optimizers, its minibatch sampler and the torch
    generator that sampler draws from."""
    return copy.deepcopy({
        "loss": experiment.losses[group].state_dict(),
        "optimizers": {name: opt.state_dict() for name, opt in experiment.optimizers[group].items()},
        "sampler": experiment.replay_buffers[group].sampler.state_dict(), "torch_rng": torch.get_rng_state()})


def _load_update_state(experiment, group: str, state: dict[str, Any]) -> None:
    experiment.losses[group].load_state_dict(state["loss"])
    for name, optimizer in experiment.optimizers[group].items():
        optimizer.load_state_dict(state["optimizers"][name])
    experiment.replay_buffers[group].sampler.load_state_dict(state["sampler"])
    torch.set_rng_state(state["torch_rng"])


def nonfinite_networks(experiment, groups=None) -> list[str]:
    """The networks of ``experiment`` (``"excavator actor"``, ``"rover critic"``, ...; of ``groups`` only, if given)
    holding a non-finite parameter."""
    return [f"{group} {network}" for group, loss in experiment.losses.items() for network in ("actor", "critic")
            if (groups is None or group in groups) and not all(torch.isfinite(p).all() for p in
                       getattr(loss, f"{network}_network_params").values(include_nested=True, leaves_only=True))]


def _shape(value) -> object:
    """A state entry's shape (a loss's state holds tensors and a few sizes)."""
    return tuple(value.shape) if torch.is_tensor(value) else value


class _MARLLearner:
    """The run-layer learner over one BenchMARL experiment per weight (module docstring)."""

    ALGORITHM = ""
    CHECKPOINT_FORMAT = 1
    algorithm_config: Any = None

    def __init__(self, config: MARLConfig):
        from benchmarl.experiment import Experiment, ExperimentConfig
        from benchmarl.models.mlp import MlpConfig

        from baselines.marl_task import CooperativeMiningTask

        logging.getLogger("torchrl").setLevel(logging.WARNING)  # one line per replay buffer it makes, else

        self.config = config
        self.env = config.env_config()
        self.layout = layout_for_seed(self.env)
        self.evaluator = TeamEvaluator(self.env, self.layout, torch.device(config.device))
        self.classes = np.asarray(self.layout.agent_classes, dtype=np.int64)
        self._scratch = tempfile.TemporaryDirectory(prefix="benchmarl-")  # BenchMARL's own files, not the run's
        steps = self.env.max_steps
        frames = config.n_envs * steps
        settings = ExperimentConfig.get_from_yaml()
        settings.__dict__.update(
            sampling_device=config.device, train_device=config.device, buffer_device=config.device,
            share_policy_params=True, prefer_continuous_actions=True, gamma=config.gamma, lr=config.lr,
            clip_grad_norm=True, clip_grad_val=config.max_grad_norm,
            on_policy_collected_frames_per_batch=frames, on_policy_n_envs_per_worker=config.n_envs,
            on_policy_n_minibatch_iters=config.ppo_epochs, on_policy_minibatch_size=frames // config.minibatches,
            max_n_frames=None, max_n_iters=2 ** 31, evaluation=False, render=False, loggers=[], create_json=False,
            save_folder=self._scratch.name, checkpoint_interval=0, checkpoint_at_end=False)
        algorithm = self.algorithm_config.get_from_yaml()
        algorithm.__dict__.update(clip_epsilon=config.clip_epsilon, entropy_coef=config.entropy_coef,
                                  lmbda=config.gae_lambda)
        actor = MlpConfig(num_cells=list(HIDDEN_SIZES), activation_class=nn.ReLU, layer_class=nn.Linear)
        critic = MlpConfig(num_cells=list(config.critic_hidden), activation_class=nn.ReLU, layer_class=nn.Linear)
        with warnings.catch_warnings():  # BenchMARL 1.5 builds TorchRL's SyncDataCollector, which TorchRL 0.11 renamed
            warnings.filterwarnings("ignore", "SyncDataCollector has been deprecated", DeprecationWarning)
            self.experiments = [
                Experiment(task=CooperativeMiningTask.of(self.env, self.layout, w, config.utility_coef),
                           algorithm_config=algorithm,
                           model_config=copy.deepcopy(actor), critic_model_config=copy.deepcopy(critic),
                           seed=config.seed * 100 + i, config=copy.deepcopy(settings))
                for i, w in enumerate(config.weights)]
        for experiment in self.experiments:
            for loss in experiment.losses.values():
                loss.normalize_advantage = config.normalize_advantage
                _allow_ratio_cap(loss)
        self._batches = [iter(experiment.collector) for experiment in self.experiments]
        self.generation = 0
        self.frames = self._start_from(config.init_from) if config.init_from else 0
        self.returns = np.full(len(config.weights), np.nan)
        self.current = np.zeros(len(config.weights))  # each weight's deterministic team's refined fraction
        self.front = RunningFront(self.layout.n_agents, n_parameters())

    def _start_from(self, run_dir: str) -> int:
        """Load the final networks of the run in ``run_dir`` (``init_from``) into every experiment; its frames."""
        from moiim.run.directory import CHECKPOINT, read_config
        from moiim.run.storage import load_checkpoint

        algorithm, values = read_config(run_dir)
        earlier = MARLConfig.from_dict(values)
        if algorithm != self.ALGORITHM or earlier.weights != self.config.weights:
            raise ValueError(f"MARLConfig.init_from={run_dir!r} is invalid: it holds a run of {algorithm} with weights "
                             f"{earlier.weights}; expected {self.ALGORITHM} with this run's {self.config.weights}")
        state = load_checkpoint(f"{run_dir}/{CHECKPOINT}")
        if state["frames"] >= self.config.total_frames:
            raise ValueError(f"MARLConfig.total_frames={self.config.total_frames} is invalid: the run it starts from "
                             f"({run_dir}) already played {state['frames']} frames; expected more")
        for experiment, saved in zip(self.experiments, state["learner"]["experiments"]):
            for group, loss in experiment.losses.items():
                own, theirs = loss.state_dict(), saved["losses"][group]
                # the networks only: the loss's other tensors are this run's settings (entropy_coeff, clip_epsilon,
                # the value estimator's gamma and lmbda), which the earlier run's would silently replace
                for network in ("actor_network_params", "critic_network_params"):  # whole, where every tensor fits
                    keys = [key for key in own if key.split(".", 1)[0] == network]
                    if all(key in theirs and _shape(theirs[key]) == _shape(own[key]) for key in keys):
                        own.update({key: theirs[key] for key in keys})
                loss.load_state_dict(own)
            experiment.collector.update_policy_weights_()
        return int(state["frames"])

    # -- the run ------------------------------------------------------------------------------------------------
    def start(self) -> None:
        self.step()

    def step(self) -> None:
        for i, experiment in enumerate(self.experiments):
            self.returns[i] = self._iteration(experiment, self._batches[i])
            if broken := nonfinite_networks(experiment):
                # raised here, before the engine refuses the NaN actions they would play, so that the error says why
                raise FloatingPointError(
                    f"{self.ALGORITHM}'s update of generation {self.generation + 1} left non-finite parameters in "
                    f"{', '.join(broken)} (the experiment of weights {self.config.weights[i]}), redone with PPO's "
                    f"log-ratio capped at {MAX_LOG_RATIO:g} too; the run directory "
                    f"keeps its last checkpoint, from which a resumed run repeats this update. Change lr or "
                    f"max_grad_norm (a step too large for float32), or entropy_coef (the bonus holds a policy's mean "
                    f"back from saturating tanh)")
        teams = torch.stack([self.team_vectors(experiment) for experiment in self.experiments])  # (W, S, D)
        evaluation = self.evaluator.evaluate(np.tile(self.classes, (len(teams), 1)), teams.reshape(-1, n_parameters()))
        self.frames += len(self.experiments) * self.config.n_envs * self.env.max_steps + evaluation.frames
        self.current = evaluation.refined_fraction
        self.front.add(evaluation.phi, evaluation.phi_normalised, evaluation.refined_fraction, teams)
        self.generation += 1

    def _iteration(self, experiment, batches) -> float:
        """One iteration of BenchMARL's ``Experiment._collection_loop``: collect, then train every group; returns
        the mean team return of the episodes collected (the reward summed over an episode, one agent's)."""
        batch = next(batches)
        experiment.total_frames += batch.numel()
        batch = batch.detach()
        config = experiment.config
        for group in experiment.train_group_map:
            group_batch = batch.exclude(*experiment._get_excluded_keys(group)).to(config.train_device)
            group_batch = experiment.algorithm.process_batch(group, group_batch).reshape(-1)
            buffer = experiment.replay_buffers[group]
            buffer.extend(group_batch.to(buffer.storage.device))
            self._update(experiment, group)
        experiment.collector.update_policy_weights_()
        experiment.n_iters_performed += 1
        group = next(iter(experiment.group_map))
        done = batch.get(("next", "done")).squeeze(-1)
        episode = batch.get(("next", group, "episode_reward"))[..., 0, 0]  # the team reward: any agent's
        return float(episode[done].mean())

    def _update(self, experiment, group: str) -> bool:
        """One class's PPO update of an iteration (its passes over the minibatches, as BenchMARL's loop runs them);
        if it leaves non-finite parameters, redone from its start with the log-ratio capped (``MAX_LOG_RATIO``).
        Whether it was redone."""
        before = _update_state(experiment, group)
        self._ppo_passes(experiment, group)
        if not nonfinite_networks(experiment, [group]):
            return False
        _load_update_state(experiment, group, before)
        loss = experiment.losses[group]
        loss.max_log_ratio = MAX_LOG_RATIO
        try:
            self._ppo_passes(experiment, group)
        finally:
            loss.max_log_ratio = math.inf
        weights = self.config.weights[self.experiments.index(experiment)]
        warnings.warn(f"{self.ALGORITHM}: generation {self.generation + 1}, weights {weights}, {group}'s update left "
                      f"non-finite parameters; redone with PPO's log-ratio capped at {MAX_LOG_RATIO:g}", RuntimeWarning)
        return True

    @staticmethod
    def _ppo_passes(experiment, group: str) -> None:
        config, on_policy = experiment.config, experiment.on_policy
        for _ in range(config.n_optimizer_steps(on_policy)):
            for _ in range(-(-config.train_batch_size(on_policy) // config.train_minibatch_size(on_policy))):
                experiment._optimizer_loop(group)

    def team_vectors(self, experiment) -> torch.Tensor:
        """``(S, D)``: each slot of the run's team plays its class's deterministic actor."""
        vectors = actor_vectors(experiment)
        return torch.stack([vectors[CLASS_NAMES[c]] for c in self.classes])

    def metrics_row(self) -> dict[str, Any]:
        row = self.front.team_metrics(self.current.mean())
        for i in range(len(self.experiments)):
            row[f"refined_w{i}"] = float(self.current[i])
            row[f"return_w{i}"] = float(self.returns[i])
        return row

    def pareto_front(self) -> tuple[pd.DataFrame, dict]:
        """The non-dominated teams of every team evaluated (one per distinct point), by the first objective."""
        return self.front.outputs(self.classes)

    # -- checkpoints --------------------------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        kind, keys, position, has_gauss, cached = np.random.get_state()
        return {
            "experiments": [{"losses": {g: loss.state_dict() for g, loss in e.losses.items()},
                             "optimizers": {g: {name: opt.state_dict() for name, opt in optimizers.items()}
                                            for g, optimizers in e.optimizers.items()},
                             # where each minibatch sampler is in its permutation (the next one draws differently)
                             "samplers": {g: buffer.sampler.state_dict() for g, buffer in e.replay_buffers.items()},
                             "total_frames": e.total_frames, "n_iters_performed": e.n_iters_performed}
                            for e in self.experiments],
            "torch_rng": torch.get_rng_state(),
            "numpy_rng": {"keys": torch.from_numpy(keys.astype(np.int64)), "position": int(position),
                          "has_gauss": int(has_gauss), "cached": float(cached), "kind": kind},
            "python_rng": list(random.getstate()[1]),
            "returns": torch.from_numpy(self.returns.copy()), "current": torch.from_numpy(self.current.copy()),
            "front": self.front.state_dict(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        for experiment, saved in zip(self.experiments, state["experiments"]):
            for group, loss in experiment.losses.items():
                loss.load_state_dict(saved["losses"][group])
                for name, optimizer in experiment.optimizers[group].items():
                    optimizer.load_state_dict(saved["optimizers"][group][name])
                experiment.replay_buffers[group].sampler.load_state_dict(saved["samplers"][group])
            experiment.total_frames, experiment.n_iters_performed = saved["total_frames"], saved["n_iters_performed"]
            experiment.collector.update_policy_weights_()
        torch.set_rng_state(state["torch_rng"])
        rng = state["numpy_rng"]
        np.random.set_state((rng["kind"], rng["keys"].numpy().astype(np.uint32), rng["position"], rng["has_gauss"],
                             rng["cached"]))
        random.setstate((3, tuple(state["python_rng"]), None))
        self.returns, self.current = state["returns"].numpy().copy(), state["current"].numpy().copy()
        self.front.load_state_dict(state["front"])


class IPPOLearner(_MARLLearner):
    """BenchMARL's IPPO: each class's critic reads its agents' own observations."""

    ALGORITHM = "ippo"

    @property
    def algorithm_config(self):
        from benchmarl.algorithms import IppoConfig

        return IppoConfig


class MAPPOLearner(_MARLLearner):
    """BenchMARL's MAPPO: each class's critic reads the global state (``MiningTorchRLEnv.state``)."""

    ALGORITHM = "mappo"

    @property
    def algorithm_config(self):
        from benchmarl.algorithms import MappoConfig

        return MappoConfig


def learner_of_run(run_dir, **changes) -> _MARLLearner:
    """The IPPO or MAPPO learner of the run in ``run_dir``, built from its ``config.json`` with ``changes`` (the
    analysis scripts replay and inspect runs through it)."""
    from moiim.run.directory import read_config

    algorithm, values = read_config(run_dir)
    learners = {learner.ALGORITHM: learner for learner in (IPPOLearner, MAPPOLearner)}
    if algorithm not in learners:
        raise ValueError(f"{run_dir}: a run of {algorithm}; expected one of {', '.join(learners)}")
    return learners[algorithm](MARLConfig.from_dict(values).replace(**changes))
