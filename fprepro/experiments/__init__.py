"""The experiments (paper IV): what is run over the evaluator and how it is judged.

The evaluator (:mod:`fprepro.eval`) scores one episode against ground truth; the experiments run many of them
and turn them into the paper's tables and the kit's studies:

- :mod:`fprepro.experiments.sweep` -- Table II, Table III and the sweeps (scale, kidnap, discrepancy), on Dask.
- :mod:`fprepro.experiments.claims` -- the paper's claims, judged only at the size that bears them.
- :mod:`fprepro.experiments.discrepancy` -- the plan-to-building discrepancy sweep (beyond the paper).
- :mod:`fprepro.experiments.gallery` -- plans the kit was not tuned on, end to end.
- :mod:`fprepro.experiments.user_plan` -- one user's plan through the whole pipeline (``run``).
- :mod:`fprepro.experiments.report` -- the headless run's notebooks and index page.
"""
