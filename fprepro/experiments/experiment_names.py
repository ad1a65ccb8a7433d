"""The experiments a sweep runs (:mod:`fprepro.experiments.sweep`): a light module, so the command line lists them
without loading the simulator."""

EXPERIMENTS = ("table2", "table3", "scale", "kidnap", "discrepancy")   # paper Table II, Table III; beyond the paper
