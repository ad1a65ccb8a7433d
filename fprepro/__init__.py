"""fprepro: a teaching and reproduction kit for *Spatial Graph-based Localization
and Navigation on Scaleless Floorplan* (Ewe, Chang, Huang, Fu).

The stages (paper Fig. 1) and their homes are listed once, in
:data:`fprepro.pipeline.PIPELINE`; :func:`fprepro.pipeline.built_stages` says
which this version has.  Shared pieces every stage imports:

- :mod:`fprepro.geometry` -- poses, similarity transforms, every pixel <-> metre conversion;
- :mod:`fprepro.scan` -- the scan type, scan images, scan IoU;
- :mod:`fprepro.sensors` -- what the sensors deliver (point clouds, odometry) and the robot's specs;
- :mod:`fprepro.stages` -- the interfaces a student may swap (GVD, encoder, pose estimator, ...).

Robot-side stages (``floorplan``, ``perception``, ``localization``, ``graph``,
``navigation``) never import the simulator (``fprepro.sim``) or the evaluator
(``fprepro.eval``), the only places that know the true pose and scale.
"""
from fprepro.errors import FpreproError

__all__ = ["FpreproError"]
__version__ = "0.1.0"
