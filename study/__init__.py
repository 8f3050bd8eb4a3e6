"""Studies on the emulator: sweeps and Monte Carlo over what a lab does not know
(``mmtool study STUDY.toml``; ``docs/experiments.md``, "Studies").

Modules (import from them directly; this package re-exports nothing):

- :mod:`.spec` -- the study file (``read_study``), its points (grid or Latin hypercube, Monte
  Carlo draws) and tasks, the seeds (``numpy.random.SeedSequence`` per point and repetition).
- :mod:`.draws` -- Monte Carlo over the identification: estimation uncertainty (each fit's
  ``param_cov``) and workspace variation (the groups' ``param_cov``), as perturbed plants.
- :mod:`.task` -- one task, a pure function of (plant, gains, parameters, seed): one row.
- :mod:`.stats` -- Wilson intervals, Kaplan-Meier medians of censored task times, paired
  comparisons by seed.
- :mod:`.summary` -- the tidy table's summaries per point and architecture, and the pairs.
- :mod:`.execute` -- running the tasks on dask.distributed (a LocalCluster or ``--scheduler``),
  chunk files, ``--resume``, failures.

dask, distributed and pyarrow are the ``study`` extra; only :mod:`.execute` imports them.
"""
