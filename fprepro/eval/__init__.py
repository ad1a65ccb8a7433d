"""The evaluator (paper IV): the only place, besides the simulator, that sees ground truth.

- :mod:`fprepro.eval.perception` -- perception against the floorplan at the true pose and scale (III-B, Fig. 5).
- :mod:`fprepro.eval.retrieval` -- realistic observations at true poses for retrieval (IV-B.1, Fig. 10).
"""
