"""The paper's localization system, one frame at a time (III-C: retrieval -> SIFT pose -> particle filter).

Per LiDAR frame the robot has its outer boundary (metres, sensor frame) and an odometry increment
(metres).  :class:`ScalelessLocalizer`:

1. embeds the outer boundary and ranks the FTG nodes by cosine similarity (III-C.1, ``f_learn``; with
   the kit's node regions, each node's best-scoring reference scan is the one SIFT is tried against);
2. fits a similarity to each of the top ``K`` (K = 10, the paper's value) with SIFT + RANSAC and keeps
   the fits whose IoU passes the validity test (III-C.2) -- each a pose in the floorplan frame and a
   scale in floorplan pixels per metre;
3. updates the online scale estimate (a robust running median of the accepted scales, in log space,
   :class:`~fprepro.localization.particle_filter.ScaleEstimator`) and runs one particle-filter step:
   motion from the odometry converted with that estimate, weights from the paper's GPS-like mixture
   (III-C.3); no update when no fit passes.

Robot side: it reads the floorplan, the encoder and its own sensor stream -- never the true scale or
pose.  :class:`PreparedFloorplan` holds what is computed once per plan (FTG, Table I attributes).

Per frame, the observation's SIFT features (step 2) are computed on a worker thread while step 1 embeds
and ranks it (:meth:`ScalelessLocalizer.retrieve` starts them, when the estimator has ``prefetch``), the
reference images of recently retrieved nodes are kept (a :class:`FeatureCache`): the same results,
sooner.  The filter's per-particle loops are compiled (``FilterConfig.kernel``,
:mod:`fprepro.localization.kernels`): the same results to a few units in the last place.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import networkx as nx
import numpy as np

from fprepro.floorplan.interpreter import Interpretation, interpret
from fprepro.floorplan.io import Floorplan
from fprepro.geometry import Pose2D
from fprepro.localization.boundary_field import BoundaryField
from fprepro.localization.particle_filter import (FilterConfig, GaussianMixtureSensorModel, ParticleFilter,
                                                  ScaleEstimator, SensorConfig)
from fprepro.localization.retrieval import REGION_SAMPLES, NodeIndex, add_node_embeddings
from fprepro.localization.sift_pose import (FeatureCache, SiftConfig, SiftPoseEstimator, add_sift_features,
                                            node_candidates)
from fprepro.scan import Scan
from fprepro.sensors import OdometryIncrement
from fprepro.stages import PoseEstimator, PoseHypothesis, SceneEncoder, SensorModel


@dataclass(frozen=True)
class LocalizerConfig:
    """The localization system's parameters (paper values where the paper gives one)."""

    k: int = 10                               # top-K retrieved nodes tried with SIFT (paper: K = 10)
    region_samples: int = REGION_SAMPLES      # the kit's node regions; 0 = the paper's one scan per node
    sift: SiftConfig = SiftConfig()
    filter: FilterConfig = FilterConfig()
    sensor: SensorConfig = SensorConfig()

    @classmethod
    def paper(cls, **kw) -> "LocalizerConfig":
        """The paper's filter (no outlier floor, no sensor resetting); retrieval and SIFT as configured."""
        return cls(filter=FilterConfig.paper(), sensor=SensorConfig.paper(), **kw)

    def with_filter_of(self, other: "LocalizerConfig") -> "LocalizerConfig":
        """This config with ``other``'s filter and sensor model (the stages after SIFT)."""
        return replace(self, filter=other.filter, sensor=other.sensor)


@dataclass
class PreparedFloorplan:
    """A floorplan ready for localization: FTG with ``f_learn`` (+ ``f_region``) and SIFT attributes."""

    plan: Floorplan
    interpretation: Interpretation
    index: NodeIndex
    config: LocalizerConfig
    _boundary_field: BoundaryField | None = field(default=None, repr=False, compare=False)

    @property
    def graph(self) -> nx.Graph:
        return self.interpretation.graph

    def boundary_field(self) -> BoundaryField:
        """The plan's walls as a likelihood field (:mod:`fprepro.localization.boundary_field`), made once."""
        if self._boundary_field is None:
            self._boundary_field = BoundaryField.from_free(self.plan.free)
        return self._boundary_field

    @classmethod
    def build(cls, plan: Floorplan, encoder: SceneEncoder, config: LocalizerConfig = LocalizerConfig(),
              interpretation: Interpretation | None = None) -> "PreparedFloorplan":
        it = interpretation or interpret(plan)
        add_node_embeddings(it.graph, plan.free, encoder, region_samples=config.region_samples)
        add_sift_features(it.graph, plan.free, config.sift)
        return cls(plan, it, NodeIndex.from_graph(it.graph), config)


@dataclass
class LocalizationStep:
    """One frame's output: the pose estimate (floorplan pixels), the scale estimate, what was accepted."""

    pose: Pose2D
    pixels_per_meter: float | None
    scale_rel_std: float | None
    hypotheses: list[PoseHypothesis]

    @property
    def estimated_m_per_px(self) -> float | None:
        """The robot's own estimate of metres per floorplan pixel (None before the first accepted fit)."""
        return None if self.pixels_per_meter is None else 1.0 / self.pixels_per_meter


@dataclass
class ScalelessLocalizer:
    """Retrieval + SIFT pose + GPS-like particle filter, stepping on (outer boundary, odometry)."""

    floorplan: PreparedFloorplan
    encoder: SceneEncoder
    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(0))
    estimator: PoseEstimator | None = None
    sensor_model: SensorModel | None = None
    scale: ScaleEstimator = field(default_factory=ScaleEstimator)
    filter_config: LocalizerConfig | None = None     # the filter and sensor model; default the floorplan's
    pf: ParticleFilter = field(init=False)
    reference_cache: FeatureCache = field(default_factory=FeatureCache)   # recent candidates' features

    def __post_init__(self):
        cfg = self.floorplan.config if self.filter_config is None else \
            self.floorplan.config.with_filter_of(self.filter_config)
        self.estimator = self.estimator or SiftPoseEstimator(cfg.sift)
        self.sensor_model = self.sensor_model or GaussianMixtureSensorModel(cfg.sensor)
        self.pf = ParticleFilter(cfg.filter, self.sensor_model, self.rng)
        if cfg.filter.boundary != "none":
            self.pf.boundary_field = self.floorplan.boundary_field()

    def start_tracking(self, pose_px: Pose2D) -> None:
        """Start from a known pose (floorplan pixels); the scale is still unknown."""
        self.pf.init_tracking(pose_px, None)

    def start_global(self) -> None:
        """No initial pose: particles uniform over the floorplan's free space."""
        self.pf.init_global(self.floorplan.plan.free)

    def retrieve(self, outer: Scan) -> list[tuple]:
        """III-C.1: the top-K nodes ``(node, score, reference)`` for one outer boundary.

        First starts the estimator's features of ``outer`` on its worker thread (``prefetch``, if it has
        one), so that :meth:`fit` of the same ``outer`` finds them ready."""
        fp = self.floorplan
        prefetch = getattr(self.estimator, "prefetch", None)
        if prefetch is not None:
            prefetch(outer)
        return fp.index.top_references(self.encoder.embed_scans([outer])[0], fp.config.k)

    def retrieve_all(self, outers: list[Scan]) -> list[list[tuple]]:
        """:meth:`retrieve` of many outer boundaries at once (a replay of a recording): one batched
        encoding, the same top-K as frame by frame to float rounding of the embeddings."""
        fp = self.floorplan
        return [fp.index.top_references(e, fp.config.k) for e in self.encoder.embed_scans(outers)]

    def fit(self, outer: Scan, retrieved: list[tuple]) -> list[PoseHypothesis]:
        """III-C.2: the accepted similarity poses of the retrieved nodes."""
        fp = self.floorplan
        candidates = node_candidates(fp.graph, retrieved, use_regions=fp.config.region_samples > 0,
                                     config=fp.config.sift, cache=self.reference_cache)
        return self.estimator.estimate(outer, candidates)

    def hypotheses(self, outer: Scan) -> list[PoseHypothesis]:
        """III-C.1 + III-C.2 on one outer boundary: accepted similarity poses of the top-K nodes."""
        return self.fit(outer, self.retrieve(outer))

    def step(self, outer: Scan, increment: OdometryIncrement) -> LocalizationStep:
        """One frame: hypotheses from the outer boundary, then the filter (:meth:`filter_step`)."""
        return self.filter_step(self.hypotheses(outer), increment, outer)

    def filter_step(self, hypotheses: list[PoseHypothesis], increment: OdometryIncrement,
                    outer: Scan | None = None) -> LocalizationStep:
        """III-C.3 on one frame's accepted hypotheses (a replay may reuse hypotheses computed once) and, for
        a frame without one, its outer boundary (``FilterConfig.boundary``)."""
        pose = self.pf.step(increment.delta, hypotheses, self.scale, outer)
        return LocalizationStep(pose, self.scale.value, self.scale.relative_std, hypotheses)
