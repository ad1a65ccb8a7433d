"""Training scans, IoU pair labels and observation corruptions (paper IV-B.1, III-C.1).

"We collect and preprocess 500 laserscan data points from each scene, then
label each data pair as positive (IoU > 0.75) or negative (IoU < 0.50).  After
augmenting the data with random rotations and crops, we train the network on 25
scenes and validate it on 2 scenes."  Positive pairs also need "their locations
[to be] close to each other" (III-C.1).

Here:

- **Plans.** Training: the generated plans ``train_seeds`` plus the HM3D-derived
  maps that are not evaluation scenes (hm3d_2, 3, 4, 6, 7, 8).  Validation: two
  generated plans of other seeds.  The evaluation scenes hm3d_1, hm3d_5, hm3d_9
  never enter; :func:`build_dataset` refuses them.
- **Scans.** ``scans_per_plan`` 360-beam virtual scans (:mod:`fprepro.floorplan.raycast`)
  at random free poses (clearance at least ``min_clearance_px``), heading 0, in pixels.
- **Pair labels.** The IoU of two scans' free areas in the common floorplan frame
  (the poses are known), as :func:`fprepro.scan.scan_iou` defines it, computed for
  all pairs of a plan at once: each scan's free polygon is rasterised on the plan's
  grid (downsampled to at most ``iou_cells`` cells) and ``|A & B| / |A | B|``
  comes from one sparse product.  Positive: IoU > ``pos_iou`` (0.75) and
  distance <= ``close_fraction`` times the smaller of the two scans'
  normalisation ranges (the 0.9-quantile range :func:`fprepro.scan.scan_image`
  scales by -- a scale-free "close").  Negative: IoU < ``neg_iou`` (0.50), or
  scans of two different plans.  Others: unused.
- **Corruptions** (:func:`corrupt_ranges`), what a real observation has that a
  virtual scan lacks: furniture-like occlusions (discs in free space that cut
  the beams behind them), the unknown scale between a metric observation and a
  pixel-unit virtual scan (ranges times a log-uniform factor in [0.5, 2]), a
  random rotation, a random crop (beams beyond a random maximum range return
  nothing), and small range noise.

Datasets are cached under :func:`fprepro.paths.cache_dir` by :func:`dataset_key`: the hash of their
config and of the source of the modules that generate them.
"""
from __future__ import annotations

import json
import sys
from dataclasses import asdict, dataclass, field

import cv2
import numpy as np
from scipy import sparse

from tqdm.auto import tqdm

from fprepro import scan as scan_module
from fprepro.errors import FpreproError
from fprepro.floorplan import generator, hm3d, io, raycast
from fprepro.floorplan.generator import generated_plans
from fprepro.floorplan.hm3d import load_hm3d
from fprepro.floorplan.io import Floorplan, clearance
from fprepro.floorplan.raycast import default_max_range, virtual_ranges
from fprepro.paths import cache_dir, code_version, config_hash, versioned_name
from fprepro.scan import DEFAULT_BEAMS, Scan, beam_angles, normalisation_ranges, roll_beams, scan_images

EVALUATION_SCENES = ("hm3d_1", "hm3d_5", "hm3d_9")
TRAIN_HM3D = ("hm3d_2", "hm3d_3", "hm3d_4", "hm3d_6", "hm3d_7", "hm3d_8")
# the code that produces a dataset: a change to any of it changes the cache key
DATASET_SOURCES = (generator, hm3d, io, raycast, scan_module)


@dataclass(frozen=True)
class CorruptionConfig:
    """Parameters of :func:`corrupt_ranges`; lengths relative to the scan's 0.9-quantile range ``q``."""

    max_blobs: int = 4                      # furniture occluders per scan: uniform in 0..max_blobs
    blob_radius: tuple[float, float] = (0.04, 0.18)   # disc radius / q
    blob_depth: tuple[float, float] = (0.35, 0.95)    # disc centre distance / range at its bearing
    scale: tuple[float, float] = (0.5, 2.0)           # log-uniform metric-vs-pixel scale factor
    crop_probability: float = 0.5
    crop_range: tuple[float, float] = (0.6, 1.6)      # maximum range / q when cropped
    noise: float = 0.01                               # relative range noise (std)
    rotate: bool = True


@dataclass(frozen=True)
class DatasetConfig:
    """Which plans, how many scans, and the pair-label thresholds (IV-B.1)."""

    train_seeds: tuple[int, ...] = tuple(range(1000, 1030))
    train_hm3d: tuple[str, ...] = TRAIN_HM3D
    val_seeds: tuple[int, ...] = (2000, 2001)
    scans_per_plan: int = 500
    beams: int = DEFAULT_BEAMS
    min_clearance_px: float = 2.0
    pos_iou: float = 0.75
    neg_iou: float = 0.50
    close_fraction: float = 0.5
    iou_cells: int = 60_000
    seed: int = 0

    def to_dict(self) -> dict:
        return json.loads(json.dumps(asdict(self)))


@dataclass
class PlanScans:
    """The scans of one plan: ranges ``(n, beams)`` px at ``xy`` ``(n, 2)`` px, pairwise IoU ``(n, n)``."""

    name: str
    ranges: np.ndarray
    xy: np.ndarray
    iou: np.ndarray
    q: np.ndarray                       # each scan's normalisation range (0.9 quantile), px
    max_range: float

    @property
    def n(self) -> int:
        return int(self.xy.shape[0])

    def close(self) -> np.ndarray:
        """``(n, n)``: the two poses are close (distance <= close_fraction * min(q_i, q_j)) -- fraction applied by caller."""
        d = np.linalg.norm(self.xy[:, None, :] - self.xy[None, :, :], axis=2)
        return d / np.minimum(self.q[:, None], self.q[None, :])

    def labels(self, config: DatasetConfig) -> np.ndarray:
        """``(n, n)`` int8: 1 positive, 0 negative, -1 unused (IV-B.1 thresholds)."""
        rel = self.close()
        lab = np.full(self.iou.shape, -1, np.int8)
        lab[self.iou < config.neg_iou] = 0
        lab[(self.iou > config.pos_iou) & (rel <= config.close_fraction)] = 1
        return lab


@dataclass
class ScanDataset:
    """Training and validation plans of one :class:`DatasetConfig`, with its hash."""

    config: DatasetConfig
    train: list[PlanScans]
    val: list[PlanScans]
    hash: str = field(default="")

    @property
    def n_train(self) -> int:
        return sum(p.n for p in self.train)


def sample_free_points(free: np.ndarray, n: int, rng: np.random.Generator, min_clearance_px: float = 2.0,
                       clear: np.ndarray | None = None) -> np.ndarray:
    """``n`` random free poses ``(x, y)`` px, uniform over cells of clearance >= ``min_clearance_px``."""
    clear = clearance(free) if clear is None else clear
    rows, cols = np.nonzero(free & (clear >= min_clearance_px))
    if rows.size == 0:
        raise FpreproError(f"no free cell has a clearance of {min_clearance_px} px; the plan is too narrow")
    k = rng.integers(0, rows.size, n)
    return np.stack([cols[k] + rng.uniform(0.25, 0.75, n), rows[k] + rng.uniform(0.25, 0.75, n)], axis=1)


def polygons(ranges: np.ndarray, xy: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Free-area polygons ``(n, beams, 2)`` of scans with heading 0 at ``xy``, in the plan frame."""
    return xy[:, None, :] + ranges[:, :, None] * np.stack([np.cos(angles), np.sin(angles)], axis=1)[None]


def pairwise_iou(ranges: np.ndarray, xy: np.ndarray, shape: tuple[int, int], max_cells: int = 60_000) -> np.ndarray:
    """IoU ``(n, n)`` of the free areas of all scans of one plan in the common plan frame."""
    h, w = shape
    f = max(1.0, float(np.sqrt(h * w / max_cells)))
    gh, gw = int(np.ceil(h / f)) + 1, int(np.ceil(w / f)) + 1
    polys = polygons(ranges, xy, beam_angles(ranges.shape[1])) / f
    rows, cols = [], []
    canvas = np.zeros((gh, gw), np.uint8)
    for i, p in enumerate(polys):
        canvas[:] = 0
        cv2.fillPoly(canvas, [np.round(p * 16).astype(np.int32).reshape(-1, 1, 2)], 1, shift=4)
        nz = np.flatnonzero(canvas)
        rows.append(np.full(nz.size, i))
        cols.append(nz)
    rows, cols = np.concatenate(rows), np.concatenate(cols)
    m = sparse.csr_matrix((np.ones(rows.size, np.float32), (rows, cols)), shape=(len(polys), gh * gw))
    inter = (m @ m.T).toarray()
    area = np.diag(inter).copy()
    union = area[:, None] + area[None, :] - inter
    return np.where(union > 0, inter / np.maximum(union, 1e-9), 0.0).astype(np.float32)


def plan_scans(plan: Floorplan, n: int, rng: np.random.Generator, config: DatasetConfig) -> PlanScans:
    """Scans at ``n`` random free poses of ``plan`` with their pairwise IoU."""
    clear = clearance(plan.free)
    xy = sample_free_points(plan.free, n, rng, config.min_clearance_px, clear)
    return scans_at(plan, xy, config, clear)


def scans_at(plan: Floorplan, xy: np.ndarray, config: DatasetConfig, clear: np.ndarray | None = None) -> PlanScans:
    """Virtual scans (heading 0) at the given free positions ``xy`` px of ``plan``, with their pairwise IoU."""
    xy = np.asarray(xy, float).reshape(-1, 2)
    clear = clearance(plan.free) if clear is None else clear
    max_range = default_max_range(plan.free.shape)
    ranges = virtual_ranges(plan.free, xy, config.beams, max_range, clear)
    iou = pairwise_iou(ranges, xy, plan.free.shape, config.iou_cells)
    return PlanScans(plan.name, ranges.astype(np.float32), xy, iou,
                     normalisation_ranges(ranges, ranges < max_range).astype(np.float32), max_range)


def dataset_plans(config: DatasetConfig) -> tuple[list[Floorplan], list[Floorplan]]:
    """The training and validation floorplans of ``config``."""
    bad = sorted(set(config.train_hm3d) & set(EVALUATION_SCENES))
    if bad:
        raise FpreproError(f"evaluation scenes {bad} must never enter training")
    if set(config.train_seeds) & set(config.val_seeds):
        raise FpreproError("validation plans must not be training plans")
    train = generated_plans(config.train_seeds) + [load_hm3d(s) for s in config.train_hm3d]
    return train, generated_plans(config.val_seeds)


def dataset_version() -> str:
    """The version of the code that generates a dataset (plans, loading, raycasting, scans, this module):
    in its key, and leading its file name (``fprepro.eval.cache.prune_cache`` removes other versions')."""
    return code_version(*DATASET_SOURCES, sys.modules[__name__])


def dataset_key(config: DatasetConfig) -> str:
    """Cache key of a dataset: its config and :func:`dataset_version`, so edited code never reuses stale scans."""
    return config_hash({"kind": "retrieval-scans-v1", **config.to_dict(), "code": dataset_version()})


def build_dataset(config: DatasetConfig = DatasetConfig(), cache: bool = True, progress: bool = True) -> ScanDataset:
    """Scans and pair IoUs for every plan of ``config``, cached by :func:`dataset_key`."""
    key = dataset_key(config)
    path = cache_dir("retrieval") / versioned_name(dataset_version(), f"scans-{key}.npz")
    if cache:
        try:
            return _load(path, config, key)
        except FileNotFoundError:        # not built yet, or pruned since (another version's)
            pass
    train, val = dataset_plans(config)
    rng = np.random.default_rng(config.seed)
    out = []
    for plan in tqdm(train + val, desc="pair generation", disable=not progress):
        out.append(plan_scans(plan, config.scans_per_plan, rng, config))
    ds = ScanDataset(config, out[:len(train)], out[len(train):], key)
    if cache:
        _save(path, ds)
    return ds


def _save(path, ds: ScanDataset) -> None:
    arrays = {}
    for split in ("train", "val"):
        for i, p in enumerate(getattr(ds, split)):
            for k in ("ranges", "xy", "iou", "q"):
                arrays[f"{split}{i}_{k}"] = getattr(p, k)
            arrays[f"{split}{i}_meta"] = np.array(json.dumps({"name": p.name, "max_range": p.max_range}))
    tmp = path.with_suffix(".tmp.npz")
    np.savez_compressed(tmp, **arrays)
    tmp.replace(path)


def _load(path, config: DatasetConfig, key: str) -> ScanDataset:
    z = np.load(path)
    splits = {}
    for split in ("train", "val"):
        plans, i = [], 0
        while f"{split}{i}_meta" in z:
            meta = json.loads(str(z[f"{split}{i}_meta"]))
            plans.append(PlanScans(meta["name"], z[f"{split}{i}_ranges"], z[f"{split}{i}_xy"],
                                   z[f"{split}{i}_iou"], z[f"{split}{i}_q"], float(meta["max_range"])))
            i += 1
        splits[split] = plans
    return ScanDataset(config, splits["train"], splits["val"], key)


# --------------------------------------------------------------------------- corruptions

def occlude(ranges: np.ndarray, q: np.ndarray, rng: np.random.Generator, cfg: CorruptionConfig) -> np.ndarray:
    """Furniture-like occlusions: random discs in each scan's free space cut the beams behind them."""
    b, n = ranges.shape
    ang = beam_angles(n)
    out = ranges.copy()
    k = rng.integers(0, cfg.max_blobs + 1, b)
    for j in range(cfg.max_blobs):
        rows = np.flatnonzero(k > j)
        if rows.size == 0:
            break
        beam = rng.integers(0, n, rows.size)
        phi = ang[beam]
        d = rng.uniform(*cfg.blob_depth, rows.size) * ranges[rows, beam]
        rho = np.minimum(rng.uniform(*cfg.blob_radius, rows.size) * q[rows], 0.8 * d)
        delta = ang[None, :] - phi[:, None]
        perp = d[:, None] * np.sin(delta)
        along = d[:, None] * np.cos(delta)
        disc = rho[:, None] ** 2 - perp ** 2
        t = along - np.sqrt(np.maximum(disc, 0.0))
        cut = (disc > 0) & (along > 0) & (t > 0)
        sub = out[rows]
        out[rows] = np.where(cut, np.minimum(sub, t), sub)
    return out


def corrupt_ranges(ranges: np.ndarray, max_range: np.ndarray, rng: np.random.Generator,
                   cfg: CorruptionConfig = CorruptionConfig()) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Corrupted copies of virtual scans ``(b, beams)``: ``(ranges, hit, max_range)`` per scan.

    Occlusion, range noise, crop, scale and rotation as listed in the module docstring.
    """
    ranges = np.asarray(ranges, np.float64)
    b, n = ranges.shape
    max_range = np.broadcast_to(np.asarray(max_range, float), (b,)).copy()
    q = normalisation_ranges(ranges, ranges < float(max_range.min()))
    r = occlude(ranges, q, rng, cfg) if cfg.max_blobs > 0 else ranges.copy()
    r = r * (1.0 + cfg.noise * rng.standard_normal(r.shape))
    crop = rng.random(b) < cfg.crop_probability
    cmax = np.where(crop, rng.uniform(*cfg.crop_range, b) * q, max_range)
    hit = (r < cmax[:, None]) & (ranges < max_range[:, None])
    r = np.minimum(r, cmax[:, None])
    s = np.exp(rng.uniform(np.log(cfg.scale[0]), np.log(cfg.scale[1]), b))
    r, cmax = r * s[:, None], cmax * s
    if cfg.rotate:
        shift = rng.integers(0, n, b)
        r, hit = roll_beams(r, shift), roll_beams(hit, shift)
    return r, hit, cmax


def render(ranges: np.ndarray, max_range, hit: np.ndarray | None = None, size: int = 64) -> np.ndarray:
    """Scan images ``(b, size, size)`` float32 through the shared renderer :func:`fprepro.scan.scan_image`."""
    mr = np.broadcast_to(np.asarray(max_range, float), (ranges.shape[0],))
    return scan_images([Scan(r, float(m), "px", 0.0, None if hit is None else hit[i])
                        for i, (r, m) in enumerate(zip(ranges, mr))], size)
