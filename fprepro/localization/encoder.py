"""The shipped scan encoder as a :class:`fprepro.stages.SceneEncoder` (paper III-C.1).

:class:`TorchScanEncoder` wraps any ``torch.nn.Module`` that maps scan images
``(B, 1, S, S)`` to unit-norm embeddings ``(B, D)``: scans are rendered with
the shared :func:`fprepro.scan.scan_images` at ``size`` S and embedded in
batches.  :func:`load_encoder` loads the shipped network ``data/encoder.pt``
after checking its SHA-256 against ``data/encoder_card.json``; the kit never
retrains silently.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Sequence

import numpy as np
import torch

from fprepro.errors import FpreproError
from fprepro.localization.model import EncoderConfig, ScanEncoder
from fprepro.paths import DATA, file_sha256
from fprepro.scan import Scan, scan_images

WEIGHTS = DATA / "encoder.pt"
CARD = DATA / "encoder_card.json"
SMALL_BATCH = 4             # batches up to this size are embedded on one intra-op thread
BATCH = 32                  # images per forward pass: on a CPU core, 32 cost a third of one at a time each, 256 more


class TorchScanEncoder:
    """A torch image encoder as a :class:`fprepro.stages.SceneEncoder`.

    ``size`` (input side S) and ``dim`` (embedding D) default to ``model.config.size`` and
    ``model.config.embedding`` (the kit's :class:`~fprepro.localization.model.ScanEncoder` has them);
    pass them for any other module.
    """

    def __init__(self, model: torch.nn.Module, size: int | None = None, dim: int | None = None, batch: int = BATCH):
        config = getattr(model, "config", None)
        size = size if size is not None else getattr(config, "size", None)
        dim = dim if dim is not None else getattr(config, "embedding", None)
        if size is None or dim is None:
            raise FpreproError("TorchScanEncoder needs size and dim: pass them, or give the model a config "
                               "with size and embedding")
        self.model, self.size, self.dim, self.batch = model, int(size), int(dim), int(batch)

    def embed_images(self, images: np.ndarray) -> np.ndarray:
        """Unit-norm embeddings ``(n, dim)`` of scan images ``(n, size, size)``, in eval mode.

        Runs under ``torch.inference_mode``; the model is switched to eval (and back) only if it is in
        training mode.  A batch of at most :data:`SMALL_BATCH` images (the robot's one query per frame)
        runs on one intra-op thread: for a single 64 x 64 image the second thread costs more than it
        gives, and a busy second core stalls it; the results are the same.
        """
        was = self.model.training
        if was:
            self.model.eval()
        out = []
        threads = torch.get_num_threads()
        small = len(images) <= SMALL_BATCH and threads > 1
        try:
            if small:
                torch.set_num_threads(1)
            with torch.inference_mode():
                for i in range(0, len(images), self.batch):
                    x = torch.from_numpy(np.ascontiguousarray(images[i:i + self.batch], np.float32))[:, None]
                    out.append(self.model(x).numpy())
        finally:
            if small:
                torch.set_num_threads(threads)
            if was:
                self.model.train(True)
        return np.concatenate(out) if out else np.zeros((0, self.dim), np.float32)

    def embed_scans(self, scans: Sequence[Scan]) -> np.ndarray:
        return self.embed_images(scan_images(list(scans), self.size))


def load_encoder(weights: Path | str = WEIGHTS, card: Path | str | None = None) -> TorchScanEncoder:
    """The shipped encoder: ``torch.load(weights_only=True)`` after checking the card's SHA-256."""
    weights = Path(weights)
    card = Path(card) if card is not None else weights.with_name(weights.stem + "_card.json")
    if not weights.exists():
        raise FpreproError(f"encoder weights {weights} are missing; train them with "
                           "'python -m fprepro train --profile full' (the kit never retrains silently)")
    if not card.exists():
        raise FpreproError(f"encoder card {card} is missing; it holds the config and SHA-256 of {weights.name}")
    info = json.loads(card.read_text())
    digest = file_sha256(weights)
    if digest != info.get("sha256"):
        raise FpreproError(f"encoder weights {weights} are corrupt: SHA-256 {digest[:12]}... does not match "
                           f"the card's {str(info.get('sha256'))[:12]}...; restore the file from git")
    try:
        state = torch.load(weights, map_location="cpu", weights_only=True)
        model = ScanEncoder(EncoderConfig.from_dict(info["encoder"]))
        model.load_state_dict(state)
    except Exception as err:  # a file that matches its hash but does not load is still a clear error
        raise FpreproError(f"encoder weights {weights} do not load: {err}") from err
    model.eval()
    return TorchScanEncoder(model)
