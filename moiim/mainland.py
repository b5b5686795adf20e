"""The mainland: one NSGA-II generation over teams that the caller has already evaluated (alg. 3, lines 4-12).

The caller evaluates the population (alg. 3, line 3: one episode per team gives ``Phi``, shape ``(M, 2)``, both
objectives **maximised**) and hands it here with the teams. :func:`next_generation` then

1. sorts the teams into Pareto fronts and computes the crowding distance within each front (lines 4-5), with
   pymoo's non-dominated sorting and NSGA-II crowding distance applied to ``-Phi`` (pymoo minimises);
2. keeps the ``e`` best teams as elites, by front, then by crowding distance, larger first, exact ties at random
   (line 6);
3. makes each of the ``M - e`` new teams (lines 7-11) from an elite ``t_x ~ U(E)`` and a non-elite ``t_y`` chosen
   by crowded binary tournament among ``T - E`` (Miller & Goldberg 1995, Deb et al. 2002):
   * the new team has ``t_y``'s slots and classes (the operators act on "the policies from the remainder of the
     teams", section 3.1);
   * crossover acts on ``t_y``'s distinct policies, in slot order (a policy that sits in several slots of ``t_y``
     is one gene: the child holds one policy in all of those slots). The partner of a policy is a policy of the
     same class drawn uniformly from ``t_x``'s slots of that class; if ``t_x`` has no policy of that class, or
     the drawn one is the same policy, the policy is kept as it is. Two readings of the paper's "single-point
     crossover ... sampling policies from low-fitness and elite teams" [A]:

     - ``crossover="policy"`` (default, spec 3): every policy is crossed with its partner, one-point on the
       flat vectors;
     - ``crossover="team"``: one-point over the team's list of ``n`` policies: a cut uniform in ``1..n-1``, and
       the head or the tail (probability 1/2 each) takes the partners, whole; the other side keeps ``t_y``'s
       policies (with ``n = 1``, the partner is taken with probability 1/2). A good elite's policies then reach
       its children intact, and mutation makes near copies;
   * mutation: each policy that crossover left in the new team (one per distinct policy of ``t_y``), with
     probability ``m_p``, perturbs ``round(m_f * D)`` distinct weights ``w`` by ``N(0, (std_scale * |w|)^2)``
     (paper 4.2.2; spec 3 [A], as MERL);
4. returns the next population: the elites (best first), then the new teams (line 12).

Every policy that a new team holds and that did not exist before is registered with its parents (``crossover``:
``t_y``'s policy and its partner; ``mutation``: the policy it perturbs, which after a team crossover may be the
elite's), all of a generation's in one batch at its end, in the order they were made. A policy neither spliced
nor mutated keeps its id: ``t_y``'s own, or the elite's when a team crossover took it whole. Random draws use a
``numpy.random.Generator``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from pymoo.operators.survival.rank_and_crowding.metrics import get_crowding_function
from pymoo.util.nds.non_dominated_sorting import NonDominatedSorting

from moiim.registry import PolicyRegistry
from moiim.run.config import check_number, check_probability
from moiim.teams import Teams
from moiim.validation import check, is_int

_CROWDING = get_crowding_function("cd")  # NSGA-II crowding distance, pymoo's implementation
CROSSOVERS = ("policy", "team")
"""The two readings of alg. 3's single-point crossover (see the module docstring)."""


@dataclass(frozen=True)
class MainlandSettings:
    """The fields of an NSGA-II mainland of teams (MOI-IM's, MO-AIM's): a mixin of a learner's config, listed
    before ``moiim.run.config.RunConfig`` in its bases, whose ``__post_init__`` it extends."""

    population_size: int = 20
    """``M``, teams on a mainland. [A] (the paper gives none)"""
    n_elites: int = 5
    """``e``, elite teams kept each generation and at migration. [A]"""
    mutation_prob: float = 0.3
    """``m_p``: probability that a policy of a new team is mutated (paper 4.2.2)."""
    mutation_fraction: float = 0.15
    """``m_f``: fraction of a mutated policy's weights perturbed (paper 4.2.2)."""
    mutation_std_scale: float = 0.1
    """Std of the Gaussian noise on a perturbed weight, relative to ``|w|`` (as MERL). [A]"""
    crossover: str = "policy"
    """The single-point crossover (module docstring): ``"policy"``, one-point on the flat vectors of two same-class
    policies; ``"team"``, one-point over the team's list of policies, which hands the elite's policies to the child
    whole. [A]"""

    def __post_init__(self) -> None:
        super().__post_init__()  # type: ignore[misc]  # RunConfig's, next in the config's bases
        owner = type(self).__name__
        for name, low in (("population_size", 2), ("n_elites", 1)):
            value = getattr(self, name)
            check(owner, name, value, is_int(value) and value >= low, f"expected an integer >= {low}")
        check(owner, "n_elites", self.n_elites, self.n_elites < self.population_size,
              f"expected fewer than population_size={self.population_size}")
        check_probability(owner, "mutation_prob", self.mutation_prob)
        check_probability(owner, "mutation_fraction", self.mutation_fraction)
        check_number(owner, "mutation_std_scale", self.mutation_std_scale, 0.0, strict=False)
        check(owner, "crossover", self.crossover, self.crossover in CROSSOVERS, f"expected one of {CROSSOVERS}")


def _check_fitness(phi: np.ndarray, n_teams: int | None = None) -> np.ndarray:
    """``phi`` as a finite float64 ``(M, 2)`` array (raises ``ValueError`` otherwise)."""
    phi = np.asarray(phi, dtype=np.float64)
    if phi.ndim != 2 or phi.shape[1] != 2 or (n_teams is not None and phi.shape[0] != n_teams):
        expected = f"({'M' if n_teams is None else n_teams}, 2)"
        raise ValueError(f"phi has shape {phi.shape}; expected {expected}, one (phi_0, phi_1) row per team")
    if not np.all(np.isfinite(phi)):
        raise ValueError("phi holds NaN or infinite values")
    return phi


def rank_and_crowding(phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pareto rank (0 = non-dominated) and crowding distance of each team, ``Phi`` maximised (alg. 3, l. 4-5).

    The crowding distance is computed within each front, as pymoo's NSGA-II does: infinite at a front's
    extremes, otherwise the sum over objectives of the normalised gap between the two neighbours, divided by
    the number of objectives.
    """
    f = -_check_fitness(phi)  # pymoo minimises
    rank = np.empty(len(f), dtype=np.int64)
    crowding = np.empty(len(f), dtype=np.float64)
    for r, front in enumerate(NonDominatedSorting().do(f)):
        rank[front] = r
        crowding[front] = _CROWDING.do(f[front])
    return rank, crowding


def select_elites(rank: np.ndarray, crowding: np.ndarray, n_elites: int, rng: np.random.Generator) -> np.ndarray:
    """Indices of the ``n_elites`` best teams, best first: lower rank first, then larger crowding distance;
    exact ties are broken at random, as pymoo's NSGA-II survival does (alg. 3, line 6). A fixed tie rule would
    freeze the elites while every team has the same ``Phi`` (all zero before any ore is refined)."""
    if not 0 <= n_elites <= len(rank):
        raise ValueError(f"n_elites={n_elites!r} is invalid: expected 0..{len(rank)}")
    return np.lexsort((rng.permutation(len(rank)), -crowding, rank))[:n_elites]


def crowded_tournament(rank: np.ndarray, crowding: np.ndarray, candidates: np.ndarray,
                       rng: np.random.Generator) -> int:
    """Binary tournament (Miller & Goldberg) with NSGA-II's crowded comparison: two distinct candidates drawn
    uniformly; the lower rank wins, then the larger crowding distance; a full tie goes to either at random."""
    candidates = np.asarray(candidates, dtype=np.int64)
    if len(candidates) == 0:
        raise ValueError("crowded_tournament needs at least one candidate")
    if len(candidates) == 1:
        return int(candidates[0])
    a, b = rng.choice(candidates, size=2, replace=False)  # random order, so the tie rule "a wins" is fair
    if (rank[b], -crowding[b]) < (rank[a], -crowding[a]):
        return int(b)
    return int(a)


def one_point_crossover(a: torch.Tensor, b: torch.Tensor, rng: np.random.Generator) -> torch.Tensor:
    """One child of a one-point crossover on two flat vectors: a cut ``p`` uniform in ``1..D-1``; the head
    ``[:p]`` comes from ``a`` or ``b`` with probability 1/2 each, the tail from the other."""
    if a.shape != b.shape or a.ndim != 1 or a.shape[0] < 2:
        raise ValueError(f"crossover needs two vectors of the same length >= 2, got {tuple(a.shape)} "
                         f"and {tuple(b.shape)}")
    cut = int(rng.integers(1, a.shape[0]))
    head, tail = (a, b) if rng.random() < 0.5 else (b, a)
    return torch.cat([head[:cut], tail[cut:]])


def mutate(vector: torch.Tensor, rng: np.random.Generator, fraction: float = 0.15,
           std_scale: float = 0.1) -> torch.Tensor:
    """A copy of ``vector`` where ``round(fraction * D)`` distinct weights ``w`` get ``+ N(0, (std_scale * |w|)^2)``
    (paper 4.2.2: ``m_f = 0.15``; spec 3 [A]: std ``0.1 |w|``, as MERL). A weight at exactly 0 stays 0."""
    out = vector.clone()
    picked = rng.choice(out.shape[0], size=int(round(fraction * out.shape[0])), replace=False)
    w = out[picked].double()
    noise = torch.from_numpy(rng.standard_normal(len(picked)))
    out[picked] = (w + std_scale * w.abs() * noise).to(out.dtype)
    return out


@dataclass(frozen=True)
class Generation:
    """The outcome of one mainland generation."""

    teams: Teams
    """The next population: ``teams[:e]`` are the elites (best first), then the ``M - e`` new teams."""
    elites: np.ndarray
    """Indices of the elites in the evaluated population, best first."""
    rank: np.ndarray
    """``(M,)`` Pareto rank of each evaluated team (0: on the Pareto front)."""
    crowding: np.ndarray
    """``(M,)`` crowding distance of each evaluated team within its front."""


def next_generation(teams: Teams, phi: np.ndarray, registry: PolicyRegistry, rng: np.random.Generator,
                    generation: int, n_elites: int, mutation_prob: float = 0.3, mutation_fraction: float = 0.15,
                    mutation_std_scale: float = 0.1, crossover: str = "policy") -> Generation:
    """One NSGA-II generation over evaluated teams (alg. 3, lines 4-12); new policies are registered in
    ``registry`` as born in ``generation``. See the module docstring for every rule."""
    phi = _check_fitness(phi, len(teams))
    if isinstance(n_elites, bool) or not isinstance(n_elites, (int, np.integer)) or not 1 <= n_elites <= len(teams):
        raise ValueError(f"n_elites={n_elites!r} is invalid: expected an integer in 1..{len(teams)} (population)")
    for name, value in (("mutation_prob", mutation_prob), ("mutation_fraction", mutation_fraction)):
        if not 0.0 <= value <= 1.0:
            raise ValueError(f"{name}={value!r} is invalid: expected a probability in [0, 1]")
    if crossover not in CROSSOVERS:
        raise ValueError(f"crossover={crossover!r} is invalid: expected one of {CROSSOVERS}")
    if not (np.isfinite(mutation_std_scale) and mutation_std_scale >= 0):
        raise ValueError(f"mutation_std_scale={mutation_std_scale!r} is invalid: expected a finite number >= 0")

    rank, crowding = rank_and_crowding(phi)
    elites = select_elites(rank, crowding, n_elites, rng)
    others = np.setdiff1d(np.arange(len(teams)), elites)
    playing = np.unique(teams.ids)
    vectors = dict(zip(playing.tolist(), registry.vectors(playing)))
    births = _Births(len(registry))
    children_ids, children_classes = [], []
    for _ in range(len(teams) - n_elites):
        x = int(elites[rng.integers(n_elites)])
        y = crowded_tournament(rank, crowding, others, rng)
        children_ids.append(_make_child(teams, x, y, vectors, births, rng, mutation_prob, mutation_fraction,
                                        mutation_std_scale, crossover))
        children_classes.append(teams.classes[y])
    births.register(registry, generation)
    new_teams = Teams(np.array(children_ids, dtype=np.int64).reshape(-1, teams.team_size),
                      np.array(children_classes, dtype=np.int64).reshape(-1, teams.team_size))
    return Generation(Teams.concatenate([teams[elites], new_teams]), elites, rank, crowding)


def progress_shaped(phi: np.ndarray, class_credits: np.ndarray, total_value: float, bonus: float) -> np.ndarray:
    """``Phi + bonus * progress`` per team (``TrainConfig.progress_bonus``), ``progress`` in ``[0, 1]``: the ore
    value its classes advanced (``class_credits (M, 3)``: discovered, excavated, refined) over three times the
    layout's ``total_value``. With ``bonus`` below the smallest step of ``Phi``, each objective orders the teams
    by ``Phi`` first and by progress among equal ``Phi``: no team overtakes one that refined more there."""
    phi = _check_fitness(phi)
    credits = np.asarray(class_credits, dtype=np.float64)
    if credits.shape != (len(phi), 3):
        raise ValueError(f"class_credits has shape {credits.shape}; expected ({len(phi)}, 3), one row per team")
    if not (np.isfinite(total_value) and total_value > 0):
        raise ValueError(f"total_value={total_value!r} is invalid: expected the layout's ore value, > 0")
    return phi + bonus * (credits.sum(axis=1) / (3 * total_value))[:, None]


class _Births:
    """The new policies of a generation, given their ids as they are made and registered together at the end: the
    registry's checks then run once per generation. Their parents are all in the evaluated population, which is
    registered already."""

    def __init__(self, first_id: int):
        self.first_id = first_id
        self.vectors: list[torch.Tensor] = []
        self.classes: list[int] = []
        self.origins: list[str] = []
        self.parents: list[tuple[int, ...]] = []

    def add(self, vector: torch.Tensor, cls: int, origin: str, parents: tuple[int, ...]) -> int:
        """The id the policy will have."""
        self.vectors.append(vector)
        self.classes.append(cls)
        self.origins.append(origin)
        self.parents.append(parents)
        return self.first_id + len(self.vectors) - 1

    def register(self, registry: PolicyRegistry, generation: int) -> None:
        if self.vectors:
            registry.add(torch.stack(self.vectors), self.classes, self.origins, generation, self.parents)


def _make_child(teams: Teams, x: int, y: int, vectors: dict[int, torch.Tensor], births: _Births,
                rng: np.random.Generator, mutation_prob: float, mutation_fraction: float, std_scale: float,
                crossover: str) -> list[int]:
    """The ids of the new team made from elite ``x`` and non-elite ``y`` (crossover, then mutation), its new
    policies added to ``births``; ``vectors`` maps the id of every policy of the population to its weights. The
    operators act on ``y``'s policies, not its slots: a policy that sits in several slots of ``y`` gives one new
    policy, in all of them."""
    own_ids = list(dict.fromkeys(int(i) for i in teams.ids[y]))  # y's distinct policies, in slot order
    own_class = {int(i): int(c) for i, c in zip(teams.ids[y], teams.classes[y])}
    from_x = _team_crossover_side(len(own_ids), rng) if crossover == "team" else np.ones(len(own_ids), bool)
    child = {}
    for own, take in zip(own_ids, from_x):
        cls = own_class[own]
        partners = teams.ids[x][teams.classes[x] == cls]
        partner = int(partners[rng.integers(len(partners))]) if take and len(partners) else own
        spliced = partner != own and crossover == "policy"
        vector = one_point_crossover(vectors[own], vectors[partner], rng) if spliced else vectors[partner]
        mutated = rng.random() < mutation_prob
        if mutated:
            vector = mutate(vector, rng, mutation_fraction, std_scale)
        if spliced:
            origin, parents = ("crossover+mutation" if mutated else "crossover"), (own, partner)
        elif mutated:
            origin, parents = "mutation", (partner,)
        else:
            child[own] = partner
            continue
        child[own] = births.add(vector, cls, origin, parents)
    return [child[int(own)] for own in teams.ids[y]]


def _team_crossover_side(n: int, rng: np.random.Generator) -> np.ndarray:
    """Which of ``n`` policies a team-level one-point crossover takes from the elite: a cut uniform in ``1..n-1``,
    the head or the tail (probability 1/2 each) from the elite; with one policy, the elite's with probability 1/2."""
    if n == 1:
        return np.array([rng.random() < 0.5])
    head = np.arange(n) < int(rng.integers(1, n))
    return head if rng.random() < 0.5 else ~head
