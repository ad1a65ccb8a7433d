"""The scan-image autoencoder of paper III-C.1: a modified ResNet-18.

"We employ a modified ResNet-18 [15] architecture as the encoder and decoder.
It is trained using pixel-wise L1 loss."  The modifications, made so that the
network trains on two CPU cores:

- input: one channel (the scan image of :func:`fprepro.scan.scan_image`),
  ``64 x 64`` by default instead of ``3 x 224 x 224``;
- the ResNet-18 layout is kept -- a stem convolution, four stages of two basic
  blocks each (``[2, 2, 2, 2]``, 16 weighted layers + stem + head = 18), stride
  2 between stages, identity shortcuts with 1x1 projections where the shape
  changes -- but widths are reduced to ``16-32-64-128`` (ResNet-18: 64-512);
- the stem is a 3x3 stride-2 convolution without max pooling;
- the head flattens the last ``128 x 4 x 4`` feature map (keeping where the
  walls are relative to the robot, which global average pooling would lose)
  and maps it linearly to the 128-d embedding, L2-normalised, so cosine
  similarity is a dot product.

The decoder mirrors the encoder: a linear layer back to ``128 x 4 x 4``, four
stages of two basic blocks (widths 128-64-32-16) with nearest-neighbour 2x
upsampling between them, then a bilinear 2x upsampling (mirroring the stride-2
stem) and a 3x3 convolution to a sigmoid output image in ``[0, 1]``.

Written with ``torch.nn`` only (no torchvision).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
import torch.nn.functional as F
from torch import nn


@dataclass(frozen=True)
class EncoderConfig:
    """Shape of the network: input ``size``, stage ``widths``, ``blocks`` per stage, ``embedding`` dim."""

    size: int = 64
    widths: tuple[int, ...] = (16, 32, 64, 128)
    blocks: tuple[int, ...] = (2, 2, 2, 2)
    embedding: int = 128

    def to_dict(self) -> dict:
        d = asdict(self)
        d["widths"], d["blocks"] = list(self.widths), list(self.blocks)
        return d

    @staticmethod
    def from_dict(d: dict) -> "EncoderConfig":
        return EncoderConfig(int(d["size"]), tuple(int(w) for w in d["widths"]),
                             tuple(int(b) for b in d["blocks"]), int(d["embedding"]))

    @property
    def final_side(self) -> int:
        """Side of the last feature map (the input halved once per stage)."""
        return self.size // 2 ** len(self.widths)


class BasicBlock(nn.Module):
    """ResNet basic block: two 3x3 conv + batch norm, identity (or 1x1 projection) shortcut."""

    def __init__(self, c_in: int, c_out: int, stride: int = 1):
        super().__init__()
        self.conv1 = nn.Conv2d(c_in, c_out, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(c_out)
        self.conv2 = nn.Conv2d(c_out, c_out, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(c_out)
        self.short = None
        if stride != 1 or c_in != c_out:
            self.short = nn.Sequential(nn.Conv2d(c_in, c_out, 1, stride, bias=False), nn.BatchNorm2d(c_out))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = F.relu(self.bn1(self.conv1(x)))
        y = self.bn2(self.conv2(y))
        return F.relu(y + (x if self.short is None else self.short(x)))


class ScanEncoder(nn.Module):
    """Scan image ``(B, 1, size, size)`` -> unit-norm embedding ``(B, embedding)``."""

    def __init__(self, config: EncoderConfig = EncoderConfig()):
        super().__init__()
        self.config = config
        w0 = config.widths[0]
        self.stem = nn.Sequential(nn.Conv2d(1, w0, 3, 2, 1, bias=False), nn.BatchNorm2d(w0), nn.ReLU(inplace=True))
        stages, c = [], w0
        for i, (w, n) in enumerate(zip(config.widths, config.blocks)):
            blocks = [BasicBlock(c, w, 1 if i == 0 else 2)] + [BasicBlock(w, w) for _ in range(n - 1)]
            stages.append(nn.Sequential(*blocks))
            c = w
        self.stages = nn.Sequential(*stages)
        side = config.final_side
        self.head = nn.Linear(c * side * side, config.embedding)

    def features(self, x: torch.Tensor) -> torch.Tensor:
        """The un-normalised code (what the decoder reads)."""
        return self.head(torch.flatten(self.stages(self.stem(x)), 1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.normalize(self.features(x), dim=1)


class ScanDecoder(nn.Module):
    """Code ``(B, embedding)`` -> reconstructed scan image ``(B, 1, size, size)`` in [0, 1]."""

    def __init__(self, config: EncoderConfig = EncoderConfig()):
        super().__init__()
        self.config = config
        self.side = config.final_side
        widths = list(config.widths[::-1])
        self.c0 = widths[0]
        self.fc = nn.Linear(config.embedding, self.c0 * self.side * self.side)
        stages, c = [], self.c0
        for i, (w, n) in enumerate(zip(widths, config.blocks[::-1])):
            up = [nn.Upsample(scale_factor=2, mode="nearest")] if i else []
            stages.append(nn.Sequential(*up, BasicBlock(c, w), *[BasicBlock(w, w) for _ in range(n - 1)]))
            c = w
        self.stages = nn.Sequential(*stages)
        self.out = nn.Sequential(nn.Upsample(scale_factor=2, mode="bilinear", align_corners=False),
                                 nn.Conv2d(c, 1, 3, 1, 1))

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        x = F.relu(self.fc(z)).view(-1, self.c0, self.side, self.side)
        return torch.sigmoid(self.out(self.stages(x)))


class ScanAutoencoder(nn.Module):
    """Stage 1 of III-C.1: encoder + decoder, trained with pixel-wise L1."""

    def __init__(self, config: EncoderConfig = EncoderConfig()):
        super().__init__()
        self.encoder = ScanEncoder(config)
        self.decoder = ScanDecoder(config)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.decoder(self.encoder.features(x))


def l1_reconstruction_loss(model: ScanAutoencoder, images: torch.Tensor) -> torch.Tensor:
    """Pixel-wise L1 between the input scan images and their reconstructions."""
    return (model(images) - images).abs().mean()
