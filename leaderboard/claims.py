"""The paper's claims, tested on the stored results of every preset that holds the runs each claim needs.

Each claim compares learners on one measure, seed by seed (a seed is a layout, so two learners' runs of one seed
played the same world): the verdict is read off the 95 % bootstrap interval of the mean paired difference
(``leaderboard.metrics.bootstrap_ci``): *holds* when every comparison the claim makes is above 0, *does not hold*
when one is below 0 or is 0 on every seed (the claimed order is absent from every layout), *cannot be told apart*
otherwise (an interval that holds 0).

==================================  =====================================================================
claim (paper figure)                measure, per run
==================================  =====================================================================
``fig3`` MOI-IM > MO-AIM > the      ``best_refined_1.5M``: MOI-IM against MO-AIM, and both against MRL,
rest                                NSGA-II and SPEA2 (``fig3-tuned``: ``moiim-tuned`` as MOI-IM)
``fig4-fastest``                    the area under the running-best curve to 1.5 M frames, over 1.5 M (the
                                    mean refined fraction over the budget): Chebyshev against the other three
                                    sampling strategies
``fig4-widest``                     the final front's extent, the range of normalised ``phi_0`` plus that of
                                    ``phi_1`` (0 for a front of one point): biased against the other three
``fig5-equal``                      the final ``mu``'s largest distance from 1/3: biased sampling's, against
                                    0.05 (near equal: every class within 5 points of a third)
``fig5-rovers``                     the final ``mu_rover``: Chebyshev against biased
``fig6-branch``                     the share of the island's lineage nodes that have ES products that have
                                    two or more children (``lineage.csv``): biased sampling's, against 0
==================================  =====================================================================

``claims.csv`` has a row per claim and preset: the claim, the preset, the verdict, and the evidence (each
learner's mean and interval, each comparison's mean difference and interval).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import pandas as pd

from leaderboard.metrics import bootstrap_ci

BUDGET = 1_500_000
CLAIM_COLUMNS = ("claim", "figure", "preset", "statement", "verdict", "evidence")
VERDICTS = ("holds", "does not hold", "cannot be told apart")
NEAR_EQUAL = 0.05
"""``fig5-equal``: a composition is near equal when every class is within this of a third."""


@dataclass(frozen=True)
class Claim:
    name: str
    figure: str
    statement: str
    measure: Callable[["Results"], pd.Series]
    """Per run, indexed by ``(preset, learner, seed)``."""
    comparisons: tuple[tuple[str, str | float], ...]
    """``(learner, other learner or a constant)`` pairs: the claim is that the first is above the second."""
    presets: tuple[str, ...]


@dataclass(frozen=True)
class Results:
    runs: pd.DataFrame
    curves: pd.DataFrame
    fronts: pd.DataFrame
    lineage: pd.DataFrame


def _indexed(frame: pd.DataFrame, values) -> pd.Series:
    return pd.Series(np.asarray(values, dtype=np.float64),
                     index=pd.MultiIndex.from_frame(frame[["preset", "learner", "seed"]]))


def refined_at_budget(results: Results) -> pd.Series:
    runs = results.runs[results.runs["source"] != "reference"]
    return _indexed(runs, runs["best_refined_1.5M"])


def mean_refined_over_budget(results: Results) -> pd.Series:
    """The running best's area to :data:`BUDGET` over :data:`BUDGET`, from ``curves.csv`` (NaN short of it)."""
    rows = []
    curves = results.curves if "best_refined" in results.curves else pd.DataFrame(columns=["preset", "learner", "seed"])
    for key, curve in curves.groupby(["preset", "learner", "seed"]):
        curve = curve.sort_values("frames")
        within = curve[curve["frames"] <= BUDGET]
        area = np.nan
        if len(within) and curve["frames"].max() >= BUDGET:
            frames, best = within["frames"].to_numpy(float), within["best_refined"].to_numpy(float)
            widths = np.diff(np.append(frames, BUDGET))  # the running best holds until the next point
            area = float((best * widths).sum()) / BUDGET
        rows.append((*key, area))
    frame = pd.DataFrame(rows, columns=["preset", "learner", "seed", "value"])
    return _indexed(frame, frame["value"])


def front_extent(results: Results) -> pd.Series:
    if results.fronts.empty:
        return pd.Series(dtype=np.float64)
    extent = results.fronts.groupby(["preset", "learner", "seed"]).agg(
        phi0=("phi0_norm", lambda x: x.max() - x.min()), phi1=("phi1_norm", lambda x: x.max() - x.min()))
    return (extent["phi0"] + extent["phi1"]).astype(np.float64)


def _final_mu(results: Results) -> pd.DataFrame:
    columns = ["mu_rover", "mu_excavator", "mu_refiner"]
    if not set(columns) <= set(results.curves.columns):
        return pd.DataFrame(columns=columns)
    final = results.curves.dropna(subset=columns).sort_values("frames")
    return final.groupby(["preset", "learner", "seed"])[columns].last()


def mu_distance_from_equal(results: Results) -> pd.Series:
    return (_final_mu(results) - 1 / 3).abs().max(axis=1).astype(np.float64)


def mu_rover(results: Results) -> pd.Series:
    return _final_mu(results)["mu_rover"].astype(np.float64)


def branching_share(results: Results) -> pd.Series:
    rows = []
    lineage = results.lineage if "parent" in results.lineage else pd.DataFrame(columns=["preset", "learner", "seed"])
    for key, tree in lineage.groupby(["preset", "learner", "seed"]):
        children = tree[tree["parent"] >= 0].groupby("parent").size()
        rows.append((*key, float((children >= 2).mean()) if len(children) else np.nan))
    frame = pd.DataFrame(rows, columns=["preset", "learner", "seed", "value"])
    return _indexed(frame, frame["value"])


_BASELINES = ("mrl", "nsga2", "spea2")
_STRATEGIES = ("moiim", "moiim-uniform", "moiim-uniform-pf")
CLAIMS = (
    Claim("fig3", "3", "MOI-IM refines more than MO-AIM, and both more than MRL, NSGA-II and SPEA2 (at 1.5 M frames)",
          refined_at_budget, (("moiim", "moaim"), *((a, b) for a in ("moiim", "moaim") for b in _BASELINES)),
          ("c3", "c4", "c3-wholemap", "c4-wholemap")),
    Claim("fig3-tuned", "3", "The same, with this package's moiim-tuned as MOI-IM", refined_at_budget,
          (("moiim-tuned", "moaim"), *((a, b) for a in ("moiim-tuned", "moaim") for b in _BASELINES)),
          ("c3", "c4", "c3-wholemap", "c4-wholemap")),
    Claim("fig4-fastest", "4", "Chebyshev sampling learns fastest (mean refined fraction over 1.5 M frames)",
          mean_refined_over_budget, tuple(("moiim-chebyshev", other) for other in _STRATEGIES),
          ("c4", "c4-wholemap")),
    Claim("fig4-widest", "4", "Biased sampling gives the widest front (the final front's extent)",
          front_extent, tuple(("moiim", other) for other in ("moiim-uniform", "moiim-uniform-pf", "moiim-chebyshev")),
          ("c4", "c4-wholemap")),
    Claim("fig5-equal", "5", f"Biased sampling keeps the classes near equal (final mu within {NEAR_EQUAL} of 1/3)",
          mu_distance_from_equal, ((NEAR_EQUAL, "moiim"),), ("c4", "c4-wholemap")),
    Claim("fig5-rovers", "5", "Chebyshev sampling adds rovers (final mu_rover above biased sampling's)",
          mu_rover, (("moiim-chebyshev", "moiim"),), ("c4", "c4-wholemap")),
    Claim("fig6-branch", "6", "NS-ES lineages branch (share of lineage parents with two or more ES children)",
          branching_share, (("moiim", 0.0),), ("c3", "c4", "c3-wholemap", "c4-wholemap")),
)


def _values(series: pd.Series, preset: str, learner: str) -> pd.Series:
    if series.empty:
        return pd.Series(dtype=np.float64)
    try:
        return series.xs((preset, learner), level=("preset", "learner")).dropna()
    except KeyError:
        return pd.Series(dtype=np.float64)


def _interval(values: np.ndarray) -> tuple[float, float, float]:
    mean, low, high = bootstrap_ci(values)
    return float(mean), float(low), float(high)


def _show(mean: float, low: float, high: float, percent: bool) -> str:
    scale, digits = (100, 1) if percent else (1, 3)
    return f"{scale * mean:.{digits}f} [{scale * low:.{digits}f}, {scale * high:.{digits}f}]"


def judge(claim: Claim, results: Results, preset: str) -> dict | None:
    """A row of ``claims.csv``, or ``None`` where the preset lacks a learner the claim compares."""
    series = claim.measure(results)
    percent = claim.measure in (refined_at_budget, mean_refined_over_budget)
    learners = sorted({x for pair in claim.comparisons for x in pair if isinstance(x, str)},
                      key=lambda name: [x for pair in claim.comparisons for x in pair].index(name))
    values = {name: _values(series, preset, name) for name in learners}
    if any(len(v) == 0 for v in values.values()):
        return None
    evidence = [f"{name} {_show(*_interval(v.to_numpy()), percent)} ({len(v)} seeds)" for name, v in values.items()]
    verdicts = []
    for first, second in claim.comparisons:
        a = values[first] if isinstance(first, str) else None
        b = values[second] if isinstance(second, str) else None
        if a is not None and b is not None:
            seeds = a.index.intersection(b.index)
            difference = (a[seeds] - b[seeds]).to_numpy()
        else:  # a learner against a constant
            difference = (a - second).to_numpy() if a is not None else (first - b).to_numpy()
        mean, low, high = _interval(difference)
        if np.all(difference == 0):
            verdicts.append("does not hold")
        elif low > 0:
            verdicts.append("holds")
        elif high < 0:
            verdicts.append("does not hold")
        else:
            verdicts.append("cannot be told apart")
        names = [x if isinstance(x, str) else f"{x:g}" for x in (first, second)]
        evidence.append(f"{names[0]} - {names[1]}: {_show(mean, low, high, percent)}"
                        + (" (equal on every seed)" if np.all(difference == 0) else ""))
    verdict = "does not hold" if "does not hold" in verdicts else \
        "holds" if all(v == "holds" for v in verdicts) else "cannot be told apart"
    return {"claim": claim.name, "figure": claim.figure, "preset": preset, "statement": claim.statement,
            "verdict": verdict, "evidence": "; ".join(evidence)}


def claims_table(results: Results) -> pd.DataFrame:
    """``claims.csv``: every claim on every preset of its own that holds the runs it needs."""
    rows = [row for claim in CLAIMS for preset in claim.presets
            if (row := judge(claim, results, preset)) is not None]
    return pd.DataFrame(rows, columns=list(CLAIM_COLUMNS))
