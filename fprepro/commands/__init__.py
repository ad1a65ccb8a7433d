"""The kit's command line, one module per stage (``python -m fprepro COMMAND``), harness code on top of Fig. 1.

Each module contributes its sub-commands through ``add_commands(subparsers)`` (:mod:`fprepro.__main__`
lists them): :mod:`~fprepro.commands.interpret` (III-A), :mod:`~fprepro.commands.perceive` (III-B),
:mod:`~fprepro.commands.localize` (``train``, ``eval-retrieval``, ``localize``, ``table2``; III-C),
:mod:`~fprepro.commands.navigate` (``navigate``, ``table3``; III-E), :mod:`~fprepro.commands.run` (the whole
pipeline on a user's plan) and :mod:`~fprepro.commands.sweep` (episodes as Dask tasks); the benchmarks of
``python -m fprepro bench TARGET`` are :mod:`fprepro.commands.bench`.  Like ``sim`` and ``eval`` this package
may import every stage and the evaluator; no robot-side stage imports it (``fprepro.architecture``).
"""
