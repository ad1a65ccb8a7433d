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
"""
from __future__ import annotations

from dataclasses import dataclass, field

import networkx as nx
import numpy as np

from fprepro.floorplan.interpreter import Interpretation, interpret
from fprepro.floorplan.io import Floorplan
from fprepro.geometry import Pose2D
from fprepro.localization.particle_filter import (FilterConfig, GaussianMixtureSensorModel, ParticleFilter,
                                                  ScaleEstimator, SensorConfig)
from fprepro.localization.retrieval import REGION_SAMPLES, NodeIndex, add_node_embeddings
from fprepro.localization.sift_pose import SiftConfig, SiftPoseEstimator, add_sift_features, node_candidates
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


@dataclass
class PreparedFloorplan:
    """A floorplan ready for localization: FTG with ``f_learn`` (+ ``f_region``) and SIFT attributes."""

    plan: Floorplan
    interpretation: Interpretation
    index: NodeIndex
    config: LocalizerConfig

    @property
    def graph(self) -> nx.Graph:
        return self.interpretation.graph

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
    pf: ParticleFilter = field(init=False)

    def __post_init__(self):
        cfg = self.floorplan.config
        self.estimator = self.estimator or SiftPoseEstimator(cfg.sift)
        self.sensor_model = self.sensor_model or GaussianMixtureSensorModel(cfg.sensor)
        self.pf = ParticleFilter(cfg.filter, self.sensor_model, self.rng)

    def start_tracking(self, pose_px: Pose2D) -> None:
        """Start from a known pose (floorplan pixels); the scale is still unknown."""
        self.pf.init_tracking(pose_px, None)

    def start_global(self) -> None:
        """No initial pose: particles uniform over the floorplan's free space."""
        self.pf.init_global(self.floorplan.plan.free)

    def hypotheses(self, outer: Scan) -> list[PoseHypothesis]:
        """III-C.1 + III-C.2 on one outer boundary: accepted similarity poses of the top-K nodes."""
        fp = self.floorplan
        query = self.encoder.embed_scans([outer])[0]
        refs = fp.index.top_references(query, fp.config.k)
        candidates = node_candidates(fp.graph, fp.plan.free, refs, use_regions=fp.config.region_samples > 0,
                                     config=fp.config.sift)
        return self.estimator.estimate(outer, candidates)

    def step(self, outer: Scan, increment: OdometryIncrement) -> LocalizationStep:
        hyps = self.hypotheses(outer)
        pose = self.pf.step(increment.delta, hyps, self.scale)
        return LocalizationStep(pose, self.scale.value, self.scale.relative_std, hyps)
