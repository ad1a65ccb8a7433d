"""fprepro: a teaching and reproduction kit for *Spatial Graph-based Localization
and Navigation on Scaleless Floorplan* (Ewe, Chang, Huang, Fu).

Stages (paper Fig. 1), one subpackage each:

- ``fprepro.floorplan`` -- III-A Floorplan Interpreter (GVD, FTG, virtual scans)
- ``fprepro.scan`` -- the scan type shared by every stage
- ``fprepro.geometry`` -- poses, similarity transforms, frame conversions
"""
from fprepro.errors import FpreproError

__all__ = ["FpreproError"]
__version__ = "0.1.0"
