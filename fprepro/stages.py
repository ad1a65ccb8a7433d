"""The stage interfaces a student may swap (``shared/DESIGN.md``, "Stage interfaces").

Each replaceable stage of the pipeline (paper Fig. 1) is a typed
:class:`typing.Protocol` here; the kit's own implementation is the default
named by the stage's configuration, and the baselines of Tables II and III are
other implementations of the same interfaces.  A replacement needs only to
satisfy the protocol -- no monkeypatching:

- :class:`GVDMethod` -- floorplan (or egocentric map) distance map -> one-pixel,
  4-connected GVD (III-A.1).  Default: :func:`fprepro.floorplan.gvd.brushfire_gvd`.
  ``InterpreterConfig(gvd=...)``, ``extract_ftg(..., gvd=...)``, ``Perception(gvd=...)``.
- :class:`SceneEncoder` -- scans -> unit-norm embeddings (III-C.1).  Default:
  :class:`fprepro.localization.encoder.TorchScanEncoder` over the shipped network.
  Training takes the model: ``train(config, model_factory=...)`` builds any
  :class:`TrainableAutoencoder`.
- :class:`PoseEstimator` -- an observation and retrieved candidate nodes ->
  similarity-pose hypotheses in the floorplan frame (III-C.2).  Default: SIFT + RANSAC.
- :class:`SensorModel` -- the particle filter's measurement model (III-C.3).
  Default: the paper's GPS-like Gaussian mixture.
- :class:`GlobalPlanner` -- a graph or grid, start and goal -> a path (III-E).
  Default: weighted A* over the hierarchical graph.

The FTG contract every stage relies on is checked by :func:`check_ftg`:
nodes carry ``x``, ``y`` (floorplan pixels, x = column, y = row) and
``clearance`` (pixels); edges carry ``length`` (pixels) and ``polyline`` (a list
of ``[x, y]`` pixel points, possibly empty).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, Sequence, runtime_checkable

import networkx as nx
import numpy as np

from fprepro.errors import FpreproError
from fprepro.geometry import Pose2D
from fprepro.scan import Scan

FTG_NODE_KEYS = ("x", "y", "clearance")
FTG_EDGE_KEYS = ("length", "polyline")


def check_ftg(graph: Any, where: str = "FTG") -> nx.Graph:
    """Validate the FTG contract (see the module docstring); return the graph or raise one clear line."""
    if not isinstance(graph, nx.Graph):
        raise FpreproError(f"{where}: expected a networkx.Graph, got {type(graph).__name__}")
    for n, d in graph.nodes(data=True):
        missing = [k for k in FTG_NODE_KEYS if k not in d]
        if missing:
            raise FpreproError(f"{where}: node {n!r} lacks {', '.join(missing)}; FTG nodes need x, y (pixels) "
                               "and clearance (pixels)")
        if not all(np.isfinite(float(d[k])) for k in FTG_NODE_KEYS):
            raise FpreproError(f"{where}: node {n!r} has a non-finite x, y or clearance")
    for u, v, d in graph.edges(data=True):
        missing = [k for k in FTG_EDGE_KEYS if k not in d]
        if missing:
            raise FpreproError(f"{where}: edge ({u!r}, {v!r}) lacks {', '.join(missing)}; FTG edges need length "
                               "(pixels) and polyline (list of [x, y] pixels)")
        if not float(d["length"]) >= 0:
            raise FpreproError(f"{where}: edge ({u!r}, {v!r}) has a negative or undefined length")
    return graph


@runtime_checkable
class GVDMethod(Protocol):
    """``gvd(distance_map) -> (H, W) bool``: a one-pixel-thick, 4-connected GVD of ``distance_map.free``.

    ``distance_map`` is a :class:`fprepro.floorplan.gvd.DistanceMap` (clearance, nearest obstacles,
    Voronoi cells); a method may use any of it, or only ``distance_map.free``.
    """

    def __call__(self, distance_map: Any) -> np.ndarray: ...


@runtime_checkable
class SceneEncoder(Protocol):
    """What retrieval needs from an encoder: ``dim`` and ``embed_scans(scans) -> (n, dim)`` unit-norm float32.

    Scans may be in any unit ("px" or "m"), scale and orientation; the encoder must cope.
    """

    dim: int

    def embed_scans(self, scans: Sequence[Scan]) -> np.ndarray: ...


@runtime_checkable
class TrainableAutoencoder(Protocol):
    """What :func:`fprepro.localization.train.train` trains (a ``torch.nn.Module``).

    ``model(images)`` reconstructs ``(B, 1, S, S)`` scan images (stage 1, L1); ``model.encoder(images)``
    gives unit-norm embeddings ``(B, D)`` (stage 2, InfoNCE) and is what gets shipped;
    ``model.encoder.config`` has ``size`` (S) and ``embedding`` (D).
    """

    encoder: Any

    def __call__(self, images: Any) -> Any: ...

    def parameters(self) -> Any: ...


@dataclass(frozen=True)
class Candidate:
    """A retrieved floorplan reference for pose estimation: a node (or one of its region references)."""

    node: Any                     # FTG node id
    xy: np.ndarray                # (2,) floorplan pixels of the reference's virtual scan origin (heading 0)
    scan: Scan                    # the reference's virtual scan (pixels)
    score: float = 0.0            # retrieval cosine similarity
    features: Any = None          # the estimator's precomputed features of ``scan`` (optional)


@dataclass(frozen=True)
class PoseHypothesis:
    """One accepted pose estimate in the floorplan frame (III-C.2)."""

    pose: Pose2D                  # robot pose, floorplan pixels and radians
    pixels_per_meter: float       # the transform's scale: floorplan pixels per metre of the observation
    iou: float                    # validity score (IoU of the transformed observation and the reference)
    node: Any = None
    inliers: int = 0


@runtime_checkable
class PoseEstimator(Protocol):
    """``estimate(observation, candidates) -> hypotheses`` (only those that pass the validity test)."""

    def estimate(self, observation: Scan, candidates: Sequence[Candidate]) -> list[PoseHypothesis]: ...


@runtime_checkable
class SensorModel(Protocol):
    """``log_likelihood(particles (N, 3) px/rad, hypotheses, pixels_per_meter) -> (N,)`` log weights."""

    def log_likelihood(self, particles: np.ndarray, hypotheses: Sequence[PoseHypothesis],
                       pixels_per_meter: float) -> np.ndarray: ...


@runtime_checkable
class GlobalPlanner(Protocol):
    """``plan(start_xy, goal_xy) -> (n, 2)`` waypoints in the planner's frame, or ``None`` if unreachable."""

    def plan(self, start_xy: np.ndarray, goal_xy: np.ndarray) -> np.ndarray | None: ...
