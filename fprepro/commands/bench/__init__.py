"""``python -m fprepro bench TARGET``: one module per target, named as the target (interpreter, perception,
retrieval, localization, navigation, sim), each ``add_arguments(parser)`` and ``run(args) -> dict``; our code
and a peer timed in the same run, medians of repeats."""
