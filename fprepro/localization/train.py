"""The two training stages of paper III-C.1 and the shipped encoder.

Stage 1 -- autoencoder: the modified ResNet-18 (:mod:`.model`) reconstructs
scan images (clean and corrupted virtual scans of the training plans) under a
pixel-wise L1 loss.  Stage 2 -- contrastive: the encoder alone is fine-tuned
with InfoNCE (:mod:`.contrastive`).  A batch takes ``plans_per_batch`` plans and
``batch_pairs / plans_per_batch`` anchor scans from each (so most negatives are
hard: other places of the same plan); each anchor's partner is, with
probability ``self_positive``, the anchor itself, else a random positive
(IoU > 0.75, close) of it.  The anchor view is the clean virtual scan, rotated
at random with probability ``anchor_rotate``; the partner view is corrupted by
:func:`.dataset.corrupt_ranges` (occlusion, scale, crop, rotation, noise) -- it
plays the robot's observation, the anchor a floorplan node's virtual scan.
In-batch pair labels come from the IV-B.1 IoU thresholds.

Everything is seeded (numpy and torch); the same config gives the same weights
on the same machine and thread count.  ``torch.set_num_threads(threads)``.

Swap points (:mod:`fprepro.stages`): ``train(config, model_factory=...)`` trains
any :class:`~fprepro.stages.TrainableAutoencoder` (default: the modified
ResNet-18 :class:`~fprepro.localization.model.ScanAutoencoder`), and
``validate(encoder, plans, config, seed)`` is called after every contrastive
epoch when given (the command line passes
:func:`fprepro.eval.retrieval.validation_metrics`; validation knows the true
poses of its scans, so it belongs to the evaluator).
"""
from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import torch
from tqdm.auto import tqdm

from fprepro.errors import FpreproError
from fprepro.localization.contrastive import info_nce
from fprepro.localization.dataset import (CorruptionConfig, DatasetConfig, PlanScans, ScanDataset, build_dataset,
                                          corrupt_ranges, render)
from fprepro.localization.encoder import TorchScanEncoder
from fprepro.localization.model import EncoderConfig, ScanAutoencoder, l1_reconstruction_loss
from fprepro.paths import file_sha256
from fprepro.scan import roll_beams
from fprepro.stages import TrainableAutoencoder


@dataclass(frozen=True)
class TrainConfig:
    """Everything that determines a trained encoder."""

    dataset: DatasetConfig = DatasetConfig()
    encoder: EncoderConfig = EncoderConfig()
    corruption: CorruptionConfig = CorruptionConfig()
    ae_epochs: int = 1
    ae_steps: int | None = 100              # stage-1 steps per epoch (None: one pass over the scans)
    ae_batch: int = 64
    ae_lr: float = 2e-3
    contrastive_epochs: int = 32
    batch_pairs: int = 128
    plans_per_batch: int = 8
    contrastive_lr: float = 1e-3
    tau: float = 0.1
    self_positive: float = 0.4
    anchor_rotate: float = 0.5
    steps_per_epoch: int | None = None      # None: one pass over the training anchors
    threads: int = 2
    seed: int = 0

    def to_dict(self) -> dict:
        return json.loads(json.dumps(asdict(self)))


def profile_config(name: str) -> TrainConfig:
    """``quick``: a tiny model on a few plans (about a minute); ``full``: the shipped encoder."""
    if name == "full":
        return TrainConfig()
    if name == "quick":
        return TrainConfig(dataset=DatasetConfig(train_seeds=(1000, 1001, 1002, 1003), train_hm3d=("hm3d_2",),
                                                 val_seeds=(2000, 2001), scans_per_plan=120),
                           encoder=EncoderConfig(size=32, widths=(8, 16, 32, 64)),
                           ae_epochs=1, ae_steps=12, ae_batch=32, contrastive_epochs=2, batch_pairs=64, plans_per_batch=4,
                           steps_per_epoch=12)
    raise FpreproError(f"unknown training profile {name!r}; use 'quick' or 'full'")


@dataclass
class TrainResult:
    """A trained encoder and its history (losses and seconds per epoch, validation metrics)."""

    encoder: torch.nn.Module
    config: TrainConfig
    dataset_hash: str
    history: list[dict] = field(default_factory=list)

    @property
    def epoch_seconds(self) -> list[float]:
        return [h["seconds"] for h in self.history]


class PairSampler:
    """Batches of (anchor, partner) scans with their in-batch negative mask (IV-B.1 labels)."""

    def __init__(self, plans: list[PlanScans], config: TrainConfig, rng: np.random.Generator):
        self.plans, self.cfg, self.rng = plans, config, rng
        self.labels = [p.labels(config.dataset) for p in plans]
        self.pos = []
        for lab in self.labels:
            off = lab.copy()
            np.fill_diagonal(off, 0)
            self.pos.append([np.flatnonzero(row == 1) for row in off])

    def batch(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(images (2B, S, S), negatives (2B, 2B) bool, plan index (2B,))``."""
        cfg, rng = self.cfg, self.rng
        k = min(cfg.plans_per_batch, len(self.plans))
        per = cfg.batch_pairs // k
        plan_ids = rng.choice(len(self.plans), k, replace=False)
        pid, a_idx, p_idx = [], [], []
        for j in plan_ids:
            a = rng.integers(0, self.plans[j].n, per)
            p = a.copy()
            for t, i in enumerate(a):
                cand = self.pos[j][i]
                if cand.size and rng.random() >= cfg.self_positive:
                    p[t] = cand[rng.integers(cand.size)]
            pid.append(np.full(per, j))
            a_idx.append(a)
            p_idx.append(p)
        pid, a_idx, p_idx = np.concatenate(pid), np.concatenate(a_idx), np.concatenate(p_idx)
        size = cfg.encoder.size
        ra = np.concatenate([self.plans[j].ranges[i][None] for j, i in zip(pid, a_idx)])
        rp = np.concatenate([self.plans[j].ranges[i][None] for j, i in zip(pid, p_idx)])
        mr = np.array([self.plans[j].max_range for j in pid])
        rot = rng.random(len(ra)) < cfg.anchor_rotate
        ra = roll_beams(ra, np.where(rot, rng.integers(0, ra.shape[1], len(ra)), 0))
        img_a = render(ra, mr, None, size)
        r, hit, cmax = corrupt_ranges(rp, mr, rng, cfg.corruption)
        img_p = render(r, cmax, hit, size)
        views_pid = np.concatenate([pid, pid])
        views_idx = np.concatenate([a_idx, p_idx])
        neg = views_pid[:, None] != views_pid[None, :]
        for j in plan_ids:
            sel = np.flatnonzero(views_pid == j)
            sub = self.labels[j][np.ix_(views_idx[sel], views_idx[sel])] == 0
            neg[np.ix_(sel, sel)] = sub
        return np.concatenate([img_a, img_p])[:, None], neg, views_pid


def ae_images(plans: list[PlanScans], n: int, size: int, rng: np.random.Generator,
              corruption: CorruptionConfig) -> np.ndarray:
    """``n`` scan images for stage 1: half clean (randomly rotated), half corrupted."""
    j = rng.integers(0, len(plans), n)
    i = np.array([rng.integers(0, plans[t].n) for t in j])
    r = np.stack([plans[a].ranges[b] for a, b in zip(j, i)])
    mr = np.array([plans[a].max_range for a in j])
    half = n // 2
    clean = render(roll_beams(r[:half], rng.integers(0, r.shape[1], half)), mr[:half], None, size)
    rc, hit, cmax = corrupt_ranges(r[half:], mr[half:], rng, corruption)
    return np.concatenate([clean, render(rc, cmax, hit, size)])[:, None]


def _progress(iterable, desc, total, progress):
    return tqdm(iterable, desc=desc, total=total, disable=not progress, leave=False)


def _epoch(step, steps: int, desc: str, progress: bool) -> tuple[list[float], int, float]:
    """Run ``step()`` (returns ``(loss, images)``) ``steps`` times: losses, images seen, seconds."""
    t0, losses, seen = time.time(), [], 0
    for _ in _progress(range(steps), desc, steps, progress):
        loss, n = step()
        losses.append(loss)
        seen += n
    return losses, seen, time.time() - t0


def _optimise(opt, loss: torch.Tensor, sched=None) -> float:
    """One gradient step on ``loss``; its value."""
    opt.zero_grad()
    loss.backward()
    opt.step()
    if sched is not None:
        sched.step()
    return float(loss.detach())


def contrastive_step(encoder: torch.nn.Module, opt, sampler: PairSampler, tau: float, sched=None) -> tuple[float, int]:
    """One stage-2 step: a batch of pairs, InfoNCE on the encoder's embeddings; ``(loss, images)``."""
    x, neg, _ = sampler.batch()
    return _optimise(opt, info_nce(encoder(torch.from_numpy(x)), torch.from_numpy(neg), tau), sched), len(x)


Validator = Callable[[TorchScanEncoder, list, "TrainConfig", int], dict]


def train(config: TrainConfig, dataset: ScanDataset | None = None, progress: bool = True, log=None,
          model_factory: Callable[[EncoderConfig], TrainableAutoencoder] = ScanAutoencoder,
          validate: Validator | None = None) -> TrainResult:
    """Run stage 1 (autoencoder, L1) then stage 2 (InfoNCE) and return the encoder.

    ``model_factory(config.encoder)`` builds the model (see the module docstring); ``validate``, if given,
    scores the encoder on the validation plans after each contrastive epoch (``history[i]["val"]``).
    """
    torch.set_num_threads(config.threads)
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    ds = dataset if dataset is not None else build_dataset(config.dataset, progress=progress)
    model = model_factory(config.encoder)
    result = TrainResult(model.encoder, config, ds.hash)
    say = log or (lambda s: None)
    n_train = ds.n_train

    def record(stage: str, epoch: int, losses: list[float], seen: int, dt: float, **extra) -> None:
        h = {"stage": stage, "epoch": epoch + 1, "loss": float(np.mean(losses)), "seconds": dt,
             "images_per_s": seen / dt, **extra}
        result.history.append(h)
        say(json.dumps(h))

    # ---- stage 1: autoencoder, pixel-wise L1
    opt = torch.optim.Adam(model.parameters(), lr=config.ae_lr)
    steps = config.ae_steps or config.steps_per_epoch or max(1, n_train // config.ae_batch)

    def ae_step():
        x = torch.from_numpy(ae_images(ds.train, config.ae_batch, config.encoder.size, rng, config.corruption))
        return _optimise(opt, l1_reconstruction_loss(model, x)), len(x)

    for epoch in range(config.ae_epochs):
        model.train()
        record("autoencoder", epoch, *_epoch(ae_step, steps, f"autoencoder epoch {epoch + 1}", progress))
    # ---- stage 2: InfoNCE fine-tuning of the encoder
    enc = model.encoder
    sampler = PairSampler(ds.train, config, rng)
    opt = torch.optim.Adam(enc.parameters(), lr=config.contrastive_lr)
    steps = config.steps_per_epoch or max(1, n_train // config.batch_pairs)
    total = config.contrastive_epochs * steps
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, config.contrastive_lr, total_steps=max(total, 2),
                                                pct_start=0.1) if total > 1 else None

    for epoch in range(config.contrastive_epochs):
        enc.train()
        run = _epoch(lambda: contrastive_step(enc, opt, sampler, config.tau, sched), steps,
                     f"contrastive epoch {epoch + 1}", progress)
        extra = {}
        if ds.val and validate is not None:
            extra["val"] = validate(TorchScanEncoder(enc), ds.val, config, config.seed)
        record("contrastive", epoch, *run, **extra)
    enc.eval()
    return result


def save_encoder(result: TrainResult, weights: Path, card: Path, extra: dict | None = None) -> dict:
    """Write the encoder's state dict and its JSON card (config, data hash, metrics, SHA-256)."""
    weights, card = Path(weights), Path(card)
    weights.parent.mkdir(parents=True, exist_ok=True)
    state = {k: v.detach().cpu().clone() for k, v in result.encoder.state_dict().items()}
    torch.save(state, weights)
    info = {"weights": weights.name, "sha256": file_sha256(weights), "bytes": weights.stat().st_size,
            "encoder": result.config.encoder.to_dict(), "train_config": result.config.to_dict(),
            "dataset_hash": result.dataset_hash, "history": result.history,
            "epoch_seconds": result.epoch_seconds, "torch": torch.__version__}
    if result.history and "val" in result.history[-1]:
        info["validation"] = result.history[-1]["val"]
    info.update(extra or {})
    card.write_text(json.dumps(info, indent=1) + "\n")
    return info
