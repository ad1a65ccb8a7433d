"""SIFT pose estimation: observation vs. retrieved node -> similarity pose (paper III-C.2).

For each retrieved node ``n_i`` the robot's observation (its outer boundary, a
:class:`~fprepro.scan.Scan` in metres, sensor frame) and the node's virtual scan
(pixels, heading 0) are rendered as scan images (:func:`fprepro.scan.scan_image`),
SIFT keypoints and descriptors are matched (Lowe's ratio test) and RANSAC fits
the 4-degree-of-freedom similarity

    p' = [[a, -b, c], [b, a, d]] p,    a = s cos(theta), b = s sin(theta),
                                       s = sqrt(a^2 + b^2), (c, d) = translation

(``cv2.estimateAffinePartial2D``).  The fit is between the two *images*; undoing
both images' centring and normalisation (:func:`unit_similarity`) gives
``H(n_i <- obs)`` from observation metres to floorplan pixels, whose scale is the
estimate of floorplan pixels per metre -- the floorplan has no scale of its own.

Validity test: the observation image warped by the fit is compared with the node
image; only fits with IoU >= ``SiftConfig.iou_threshold`` are kept.  The pose is
(:func:`robot_pose`)

    T(fp <- robot) = T(fp <- n_i) . H(n_i <- obs) . T(obs <- robot)

with ``T(fp <- n_i)`` the translation to the node (virtual scans have heading 0)
and ``T(obs <- robot)`` the identity (the outer boundary is centred on the robot).

Table I keeps each FTG node's SIFT keypoints ``sift_uv`` and descriptors
``sift_desc`` (:func:`add_sift_features`), so a frame only computes the
observation's features; :func:`node_candidates` turns retrieved nodes into
:class:`~fprepro.stages.Candidate` objects carrying them.

Cost (the robot's per-frame budget): :meth:`SiftPoseEstimator.prefetch` computes the observation's
features on a worker thread (OpenCV releases the GIL) while the caller embeds and ranks it, and
:class:`FeatureCache` keeps the redrawn reference images of recently retrieved nodes; both change only
when work is done, never its result.

Determinism: OpenCV's RANSAC point-set registrator draws its samples from a
local generator with a fixed seed, so a fit is reproducible without touching
OpenCV's global RNG (``cv2.setRNGSeed`` is not needed and not called).
"""
from __future__ import annotations

import os
import threading
from collections import OrderedDict
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any, Callable, Hashable, Sequence

import cv2
import networkx as nx
import numpy as np

from fprepro.errors import FpreproError
from fprepro.floorplan.io import clearance as clearance_map
from fprepro.floorplan.raycast import default_max_range, virtual_scans
from fprepro.geometry import Pose2D, Similarity2D
from fprepro.scan import Scan, scan_image
from fprepro.stages import Candidate, PoseHypothesis, check_ftg

MIN_IMAGE_SIZE = 32
BUILD_THREADS = 4                # add_sift_features' detection threads at most (and at most the CPUs)


@dataclass(frozen=True)
class SiftConfig:
    """Parameters of SIFT matching, RANSAC and the validity test (image lengths in scan-image pixels)."""

    image_size: int = 128            # scan-image side S (pixels)
    ratio: float = 0.75              # Lowe ratio test: best / second-best descriptor distance
    ransac_threshold_px: float = 3.0 # RANSAC reprojection threshold in the reference image
    min_matches: int = 4             # fewer ratio-test matches (or RANSAC inliers): no transform
    # Validity test, from measurements on hm3d_1 (node scan vs a clean scan at a free point <= 1 m away,
    # 0.025 m/px, random heading; 200 pairs, S=128): fits within 0.5 m of the truth have IoU median 0.86,
    # 5th percentile 0.61; wrong fits, and fits against a node > 5 m away, have IoU at most 0.55
    # (95th percentile 0.49).  At 0.6 none of those is accepted and 77 % of all pairs give an accepted
    # correct pose (0.5: 79 % but wrong ones pass; 0.7: 68 %).  Notebook 05's full profile (200 pairs,
    # another seed) found 2 of 114 wrong fits accepted (IoU 0.70-0.71: look-alike rooms at another size,
    # which the scale-normalised IoU cannot tell apart) -- 1.1 % of accepted fits.
    iou_threshold: float = 0.6
    max_iters: int = 2000            # RANSAC iterations at most
    confidence: float = 0.99         # RANSAC confidence

    def __post_init__(self):
        if int(self.image_size) < MIN_IMAGE_SIZE:
            raise FpreproError(f"SIFT image_size must be at least {MIN_IMAGE_SIZE} px, got {self.image_size}")
        if not 0.0 < float(self.ratio) <= 1.0:
            raise FpreproError(f"SIFT ratio must be in (0, 1], got {self.ratio}")
        if int(self.min_matches) < 2:
            raise FpreproError(f"SIFT min_matches must be at least 2 (a similarity needs 2 points), "
                               f"got {self.min_matches}")
        if not float(self.ransac_threshold_px) > 0:
            raise FpreproError(f"ransac_threshold_px must be positive, got {self.ransac_threshold_px}")
        if not 0.0 < float(self.confidence) < 1.0 or int(self.max_iters) < 1:
            raise FpreproError(f"RANSAC needs 0 < confidence < 1 and max_iters >= 1, got "
                               f"{self.confidence} and {self.max_iters}")


@dataclass(frozen=True)
class ScanFeatures:
    """A scan image and its SIFT features; keypoints are image ``(u, v) = (column, row)``."""

    image: np.ndarray                # (S, S) float32 in [0, 1], scan origin at (S/2, S/2)
    pixels_per_unit: float           # image pixels per scan unit (scan_image's normalisation)
    unit: str                        # the scan's unit, "px" or "m"
    keypoints: np.ndarray            # (k, 2) float32
    descriptors: np.ndarray          # (k, 128) float32

    @property
    def size(self) -> int:
        return int(self.image.shape[0])


# --------------------------------------------------------------------------- features and matching

def _check_scan(scan: Scan) -> None:
    if not isinstance(scan, Scan):
        raise FpreproError(f"SIFT pose estimation needs a fprepro.scan.Scan, got {type(scan).__name__}")
    if not scan.hit.any():
        raise FpreproError("the scan has no beam with a return; SIFT needs a scan that sees at least one wall")


def sift_detect(image: np.ndarray, sift: Any) -> tuple[np.ndarray, np.ndarray]:
    """SIFT keypoints ``(k, 2)`` and descriptors ``(k, 128)`` (float32) of a [0, 1] float image."""
    img = np.clip(np.rint(np.asarray(image) * 255.0), 0, 255).astype(np.uint8)
    kps, desc = sift.detectAndCompute(img, None)
    uv = np.array([k.pt for k in kps], np.float32).reshape(-1, 2)
    desc = np.zeros((0, 128), np.float32) if desc is None else desc.astype(np.float32)
    return uv, desc


def scan_features(scan: Scan, config: SiftConfig = SiftConfig(), sift: Any = None,
                  pixels_per_unit: float | None = None) -> ScanFeatures:
    """Render ``scan`` (:func:`fprepro.scan.scan_image`, ``config.image_size``) and run SIFT on it.

    ``sift``: a ``cv2.SIFT`` detector (one per estimator; a new one if ``None``).
    ``pixels_per_unit``: force the image scale (default: scan_image's normalisation).
    """
    _check_scan(scan)
    img = scan_image(scan, int(config.image_size), pixels_per_unit=pixels_per_unit)
    uv, desc = sift_detect(img.image, cv2.SIFT_create() if sift is None else sift)
    return ScanFeatures(img.image, img.pixels_per_unit, scan.unit, uv, desc)


def match_features(a: ScanFeatures, b: ScanFeatures, ratio: float = 0.75) -> tuple[np.ndarray, np.ndarray]:
    """Matched keypoints ``(m, 2)`` of ``a`` and ``b``: nearest descriptor of ``b`` for each of ``a``,
    kept when it beats the second nearest by Lowe's ``ratio``.  Empty when ``b`` has < 2 keypoints."""
    empty = np.zeros((0, 2), np.float32)
    if len(a.descriptors) < 1 or len(b.descriptors) < 2:
        return empty, empty.copy()
    # the two nearest train descriptors of every query: cv2.BFMatcher(NORM_L2).knnMatch(k=2)'s own
    # computation (it calls batchDistance), returned as arrays instead of DMatch objects
    dist, idx = cv2.batchDistance(np.asarray(a.descriptors, np.float32), np.asarray(b.descriptors, np.float32),
                                  cv2.CV_32F, normType=cv2.NORM_L2, K=2)
    keep = dist[:, 0].astype(float) < ratio * dist[:, 1].astype(float)
    return a.keypoints[np.flatnonzero(keep)], b.keypoints[idx[keep, 0]]


def image_similarity(pts_obs: np.ndarray, pts_ref: np.ndarray,
                     config: SiftConfig = SiftConfig()) -> tuple[Similarity2D | None, int]:
    """RANSAC similarity obs-image -> ref-image from matched points and its inlier count
    (``None, 0`` with fewer than ``config.min_matches`` matches or inliers)."""
    if len(pts_obs) < config.min_matches:
        return None, 0
    m, inl = cv2.estimateAffinePartial2D(np.asarray(pts_obs, np.float32), np.asarray(pts_ref, np.float32),
                                         method=cv2.RANSAC, ransacReprojThreshold=float(config.ransac_threshold_px),
                                         maxIters=int(config.max_iters), confidence=float(config.confidence))
    inliers = int(np.count_nonzero(inl)) if inl is not None else 0
    if m is None or inliers < config.min_matches or not np.all(np.isfinite(m)):
        return None, inliers
    h = Similarity2D.from_matrix(m)
    return (h, inliers) if h.scale > 0 else (None, inliers)


def image_frame(feat: ScanFeatures) -> Similarity2D:
    """Scan units -> image pixels of a scan image: ``u = ppu * p + (S/2, S/2)``."""
    c = feat.size / 2.0
    return Similarity2D(feat.pixels_per_unit, 0.0, (c, c))


def unit_similarity(h_img: Similarity2D, obs: ScanFeatures, ref: ScanFeatures) -> Similarity2D:
    """``H(ref <- obs)`` in the scans' own units (obs unit -> ref unit) from the image-to-image fit:
    ``N_ref^-1 . H_img . N_obs`` with ``N`` each image's :func:`image_frame`.  Its scale is ref units
    per obs unit -- floorplan pixels per metre for an observation in metres against a virtual scan."""
    return image_frame(ref).inverse().compose(h_img.compose(image_frame(obs)))


def image_iou(obs: ScanFeatures, ref: ScanFeatures, h_img: Similarity2D) -> float:
    """IoU of the observation image warped by ``h_img`` and the reference image (both thresholded at 0.5)."""
    s = ref.size
    warped = cv2.warpAffine(obs.image, h_img.matrix()[:2].astype(np.float32), (s, s), flags=cv2.INTER_LINEAR,
                            borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)
    a, b = warped > 0.5, ref.image > 0.5
    union = np.count_nonzero(a | b)
    return float(np.count_nonzero(a & b) / union) if union else 0.0


def robot_pose(ref_xy: np.ndarray, h_ref_obs: Similarity2D) -> tuple[Pose2D, float]:
    """Robot pose in the floorplan frame and pixels per metre:
    ``T(fp <- robot) = T(fp <- node) . H(node <- obs) . T(obs <- robot)``."""
    x, y = np.asarray(ref_xy, float).reshape(2)
    t_fp_node = Similarity2D(1.0, 0.0, (float(x), float(y)))     # virtual scan at the node, heading 0
    t_obs_robot = Similarity2D(1.0, 0.0, (0.0, 0.0))             # sensor at the robot centre
    t_fp_robot = t_fp_node.compose(h_ref_obs).compose(t_obs_robot)
    return t_fp_robot.apply_pose(Pose2D(0.0, 0.0, 0.0)), float(t_fp_robot.scale)


# --------------------------------------------------------------------------- the estimator

_POOL: tuple[int, ThreadPoolExecutor] | None = None      # (pid, one worker thread) for prefetches


def _worker_pool() -> ThreadPoolExecutor:
    """The process's prefetch thread (a new one after a fork: threads do not survive it)."""
    global _POOL
    if _POOL is None or _POOL[0] != os.getpid():
        _POOL = (os.getpid(), ThreadPoolExecutor(max_workers=1, thread_name_prefix="sift-prefetch"))
    return _POOL[1]


class SiftPoseEstimator:
    """The kit's :class:`~fprepro.stages.PoseEstimator`: SIFT + RANSAC + IoU test (III-C.2)."""

    def __init__(self, config: SiftConfig = SiftConfig()):
        self.config = config
        self.sift = cv2.SIFT_create()
        self._worker_sift = None           # the prefetch thread's own detector
        self._pending = None               # (scan, future) of the last prefetch not yet used

    def prefetch(self, scan: Scan) -> None:
        """Start :meth:`features` of ``scan`` on a worker thread; the next :meth:`features` call for this
        very object (``is``) waits for that result instead of computing it (errors are raised there)."""
        if self._worker_sift is None:
            self._worker_sift = cv2.SIFT_create()
        self._pending = (scan, _worker_pool().submit(scan_features, scan, self.config, self._worker_sift))

    def features(self, scan: Scan) -> ScanFeatures:
        pending = self._pending
        if pending is not None and pending[0] is scan:
            self._pending = None
            return pending[1].result()
        return scan_features(scan, self.config, self.sift)

    def match(self, obs_feat: ScanFeatures, ref_feat: ScanFeatures) -> tuple[Similarity2D | None, int, float]:
        """Image fit obs -> ref, its inliers and the validity IoU (0 without a fit)."""
        h_img, inliers = image_similarity(*match_features(obs_feat, ref_feat, self.config.ratio), self.config)
        return h_img, inliers, (image_iou(obs_feat, ref_feat, h_img) if h_img is not None else 0.0)

    def candidate_features(self, candidate: Candidate) -> ScanFeatures:
        f = candidate.features
        ok = isinstance(f, ScanFeatures) and f.size == self.config.image_size
        return f if ok else self.features(candidate.scan)

    def estimate(self, observation: Scan, candidates: Sequence[Candidate]) -> list[PoseHypothesis]:
        """Valid pose hypotheses (IoU >= threshold), best IoU first."""
        obs = self.features(observation)
        out = []
        for cand in candidates:
            ref = self.candidate_features(cand)
            h_img, inliers, iou = self.match(obs, ref)
            if h_img is None or iou < self.config.iou_threshold:
                continue
            pose, ppm = robot_pose(cand.xy, unit_similarity(h_img, obs, ref))
            out.append(PoseHypothesis(pose, ppm, iou, cand.node, inliers))
        return sorted(out, key=lambda h: -h.iou)


# --------------------------------------------------------------------------- Table I node attributes

def _node_xy(graph: nx.Graph, nodes: list) -> np.ndarray:
    return np.array([[graph.nodes[n]["x"], graph.nodes[n]["y"]] for n in nodes], float).reshape(-1, 2)


def _detect_all(scans: Sequence[Scan], config: SiftConfig) -> list[ScanFeatures]:
    """:func:`scan_features` of every scan, on up to :data:`BUILD_THREADS` threads (OpenCV releases the
    GIL; each thread has its own detector), in order."""
    local = threading.local()

    def one(scan: Scan) -> ScanFeatures:
        if not hasattr(local, "sift"):
            local.sift = cv2.SIFT_create()
        return scan_features(scan, config, local.sift)

    workers = max(1, min(BUILD_THREADS, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
                         else (os.cpu_count() or 1), len(scans)))
    if workers == 1:
        return [one(s) for s in scans]
    with ThreadPoolExecutor(max_workers=workers, thread_name_prefix="sift-build") as pool:
        return list(pool.map(one, scans, chunksize=16))


def _stored_scans(graph: nx.Graph, nodes: list, free: np.ndarray, beams: int) -> tuple[list, list]:
    """Every node's virtual scan and its region references' (``region_xy``) scans: the ones
    :func:`~fprepro.localization.retrieval.add_node_embeddings` kept (``virtual_scans``) where their
    origins, ``beams`` and range match, the others cast here -- all in one :func:`virtual_scans` call."""
    max_range = default_max_range(free.shape)
    origins = [np.vstack([[graph.nodes[n]["x"], graph.nodes[n]["y"]],
                          np.asarray(graph.nodes[n].get("region_xy", np.zeros((0, 2))), float).reshape(-1, 2)])
               for n in nodes]

    def kept(node, xy):
        v = graph.nodes[node].get("virtual_scans")
        ok = (isinstance(v, dict) and np.array_equal(np.asarray(v.get("xy")), xy) and len(v["scans"]) == len(xy)
              and all(isinstance(s, Scan) and s.beams == beams and s.max_range == max_range for s in v["scans"]))
        return list(v["scans"]) if ok else None

    have = [kept(n, xy) for n, xy in zip(nodes, origins)]
    todo = [xy for xy, h in zip(origins, have) if h is None]
    cast = iter(virtual_scans(free, np.concatenate(todo), beams, max_range, clearance_map(free)) if todo else [])
    scans = [h if h is not None else [next(cast) for _ in xy] for xy, h in zip(origins, have)]
    return [s[0] for s in scans], [s[1:] for s in scans]


class RegionFeatures:
    """A node's region references' SIFT features ``(uv, desc, ppu, scan)``, detected on first use and kept.

    A floorplan has some thirty references per node (thousands in all) and a route retrieves a few hundred
    of them, so the detection waits for a retrieval to ask (:func:`_reference`); ``features[r]`` is
    :func:`scan_features` of ``scans[r]``, the same whenever it is computed.  Pickles with what it has."""

    def __init__(self, scans: Sequence[Scan], config: SiftConfig):
        self.scans, self.config, self._done = list(scans), config, {}

    def __len__(self) -> int:
        return len(self.scans)

    def __getitem__(self, r: int) -> tuple:
        if r not in self._done:
            f = scan_features(self.scans[r], self.config)
            self._done[r] = (f.keypoints, f.descriptors, f.pixels_per_unit, self.scans[r])
        return self._done[r]

    @property
    def detected(self) -> int:
        """How many references have their features so far."""
        return len(self._done)


def add_sift_features(graph: nx.Graph, free: np.ndarray, config: SiftConfig = SiftConfig(),
                      beams: int = 360) -> None:
    """Set Table I's SIFT attributes on every FTG node, from its virtual scan (heading 0):

    ``sift_uv`` (k, 2) keypoints, ``sift_desc`` (k, 128) descriptors, ``sift_ppu`` the image's pixels per
    floorplan pixel, ``sift_size`` the image side and ``sift_scan`` the virtual scan itself (kept for the
    IoU test, so no frame casts rays again).  A node with ``region_xy`` (m, 2) (the kit's node regions,
    :func:`fprepro.localization.retrieval.add_node_embeddings`) also gets ``region_sift``: a
    :class:`RegionFeatures` of the virtual scans at those points, ``(uv, desc, ppu, scan)`` each, detected
    when a retrieval first asks for one.  Virtual scans that ``add_node_embeddings`` kept are reused;
    the others are cast in one batch, and the nodes' own detection runs on several threads
    (:func:`_detect_all`): the same features as one scan at a time.
    """
    check_ftg(graph)
    nodes = list(graph.nodes)
    if not nodes:
        raise FpreproError("the FTG has no nodes to give SIFT features")
    own, regions = _stored_scans(graph, nodes, free, beams)
    for n, scan, f in zip(nodes, own, _detect_all(own, config)):
        graph.nodes[n].update(sift_uv=f.keypoints, sift_desc=f.descriptors, sift_ppu=f.pixels_per_unit,
                              sift_size=int(config.image_size), sift_scan=scan)
        graph.nodes[n].pop("region_sift", None)
    for n, scans in zip(nodes, regions):
        if scans:
            graph.nodes[n]["region_sift"] = RegionFeatures(scans, config)


def _reference(graph: nx.Graph, node: Any, ref: int | None, use_regions: bool) -> list[tuple[int, np.ndarray, tuple]]:
    """``[(r, xy, (uv, desc, ppu, scan))]`` of a node's reference ``ref`` (None/-1: the node's own scan,
    ``r = -1``; with ``use_regions`` and ``ref`` None also every region reference ``r = 0, 1, ...``)."""
    d = graph.nodes[node]
    if "sift_uv" not in d:
        raise FpreproError(f"FTG node {node!r} has no SIFT features; call add_sift_features first")
    own = [(-1, np.array([d["x"], d["y"]], float), (d["sift_uv"], d["sift_desc"], d["sift_ppu"], d["sift_scan"]))]
    if not use_regions:
        return own
    rxy = np.asarray(d.get("region_xy", np.zeros((0, 2))), float).reshape(-1, 2)
    regions = d.get("region_sift", [])
    if len(regions) != len(rxy):
        raise FpreproError(f"FTG node {node!r} has region_xy but no matching region_sift; "
                           "call add_sift_features after add_node_embeddings")
    if ref is None:
        return own + [(r, rxy[r], regions[r]) for r in range(len(rxy))]
    if ref < 0:
        return own
    if ref >= len(regions):
        raise FpreproError(f"FTG node {node!r} has {len(regions)} region references, asked for number {ref}")
    return [(ref, rxy[ref], regions[ref])]


class FeatureCache:
    """The ``maxsize`` most recently used reference :class:`ScanFeatures`, by key (least recent dropped)."""

    def __init__(self, maxsize: int = 256):
        self.maxsize = int(maxsize)
        self._items: OrderedDict = OrderedDict()

    def __len__(self) -> int:
        return len(self._items)

    def get(self, key: Hashable, make: Callable[[], ScanFeatures]) -> ScanFeatures:
        """The features under ``key``, made (and kept) by ``make()`` when missing."""
        if key in self._items:
            self._items.move_to_end(key)
            return self._items[key]
        value = self._items[key] = make()
        if len(self._items) > self.maxsize:
            self._items.popitem(last=False)
        return value


def _stored_features(ref: tuple, config: SiftConfig) -> ScanFeatures:
    """:class:`ScanFeatures` from a node's stored ``(uv, desc, ppu, scan)``: only the image is redrawn."""
    uv, desc, ppu, scan = ref
    img = scan_image(scan, int(config.image_size), pixels_per_unit=float(ppu))
    return ScanFeatures(img.image, float(ppu), scan.unit, np.asarray(uv, np.float32), np.asarray(desc, np.float32))


def node_candidates(graph: nx.Graph, nodes_scores: Sequence[tuple], use_regions: bool = True,
                    config: SiftConfig = SiftConfig(), cache: FeatureCache | None = None) -> list[Candidate]:
    """Candidates for retrieved nodes, their SIFT features taken from the node attributes.

    ``nodes_scores`` rows are ``(node, score)`` or ``(node, score, reference)``:

    - ``(node, score)``: the node's own virtual scan and, with ``use_regions``, every one of its region
      references (``region_xy``) -- up to 1 + region_samples candidates per node;
    - ``(node, score, reference)``: one scan only -- ``reference`` None or -1 is the node's own scan,
      ``r >= 0`` its region reference ``r`` (ignored without ``use_regions``).

    Keypoints, descriptors and virtual scans are the stored ones; only the scan images (for the IoU
    test) are redrawn -- or taken from ``cache`` (a :class:`FeatureCache` the caller keeps for this graph
    and config; keyed by node and reference), where a recent frame drew them.  ``config.image_size``
    must be the one the features were computed with.
    """
    rows = []
    for item in nodes_scores:
        node, score = item[0], float(item[1])
        ref = item[2] if len(item) > 2 else None
        ref = -1 if (len(item) > 2 and ref is None) else ref
        if node not in graph:
            raise FpreproError(f"retrieved node {node!r} is not in the FTG")
        size = graph.nodes[node].get("sift_size", config.image_size)
        if size != config.image_size:
            raise FpreproError(f"FTG SIFT features were computed at image_size {size}, the estimator uses "
                               f"{config.image_size}; rerun add_sift_features with the estimator's config")
        rows += [(node, score, xy, f, (node, r)) for r, xy, f in _reference(graph, node, ref, use_regions)]
    return [Candidate(node, xy, f[3], score, _stored_features(f, config) if cache is None else
                      cache.get(key, lambda f=f: _stored_features(f, config)))
            for node, score, xy, f, key in rows]
