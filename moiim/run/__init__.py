"""The run layer: what every learner's run is made of, MOI-IM's and every baseline's alike (spec 4.0).

* :mod:`moiim.run.config` -- ``RunConfig``, the fields every run has, which every learner's config extends;
* :mod:`moiim.run.loop` -- ``train(learner_cls, config, out)``, the resumable loop, and the ``Learner`` protocol;
* :mod:`moiim.run.directory` -- the run directory's files and columns;
* :mod:`moiim.run.fronts` -- the Pareto front and hypervolume of a run's normalised ``Phi``;
* :mod:`moiim.run.plot` -- a run's ``training.png``;
* :mod:`moiim.run.storage` -- atomic writes and weights-only checkpoints;
* :mod:`moiim.run.cli` -- the flags of ``python -m moiim train`` and ``python -m baselines train``.

It sits below every learner and imports none: ``moiim.train`` and the ``baselines`` learners import it, and the
``leaderboard`` reads what it wrote.
"""
