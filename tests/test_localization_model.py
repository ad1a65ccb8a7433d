"""Known answers for the retrieval network (paper III-C.1): InfoNCE, embeddings, a few training steps."""
import math

import numpy as np
import pytest
import torch

from fprepro.localization.contrastive import info_nce
from fprepro.localization.model import EncoderConfig, ScanAutoencoder, ScanEncoder, l1_reconstruction_loss


def test_info_nce_matches_hand_computation():
    # two pairs in 2-D: views 0,1 anchors, 2,3 their positives
    z = torch.tensor([[1.0, 0.0], [0.0, 1.0], [0.6, 0.8], [0.8, 0.6]])
    neg = torch.ones(4, 4, dtype=torch.bool)          # every other view is a negative
    tau = 0.5
    # by hand: row 0: s01 = 0, s02 = 0.6 (positive), s03 = 0.8
    #   l0 = -0.6/tau + log(e^{0/tau} + e^{0.6/tau} + e^{0.8/tau})
    # row 1 (positive 3): s10 = 0, s12 = 0.8, s13 = 0.6
    # row 2 (positive 0): s20 = 0.6, s21 = 0.8, s23 = 0.96
    # row 3 (positive 1): s30 = 0.8, s31 = 0.6, s32 = 0.96
    e = math.exp
    l0 = -1.2 + math.log(e(0) + e(1.2) + e(1.6))
    l1 = -1.2 + math.log(e(0) + e(1.6) + e(1.2))
    l2 = -1.2 + math.log(e(1.2) + e(1.6) + e(1.92))
    l3 = -1.2 + math.log(e(1.6) + e(1.2) + e(1.92))
    assert float(info_nce(z, neg, tau)) == pytest.approx((l0 + l1 + l2 + l3) / 4, abs=1e-6)


def test_info_nce_leaves_unused_pairs_out():
    z = torch.tensor([[1.0, 0.0], [0.0, 1.0], [0.6, 0.8], [0.8, 0.6]])
    neg = torch.zeros(4, 4, dtype=torch.bool)          # nothing negative: only the positive is left
    assert float(info_nce(z, neg, 0.5)) == pytest.approx(0.0, abs=1e-6)
    neg[0, 3] = True                                   # one negative for row 0 only
    e = math.exp
    expect = (-1.2 + math.log(e(1.2) + e(1.6))) / 4
    assert float(info_nce(z, neg, 0.5)) == pytest.approx(expect, abs=1e-6)


def test_embeddings_are_unit_norm_and_128d():
    torch.manual_seed(0)
    enc = ScanEncoder(EncoderConfig()).eval()
    with torch.no_grad():
        z = enc(torch.rand(5, 1, 64, 64))
    assert z.shape == (5, 128)
    assert torch.allclose(z.norm(dim=1), torch.ones(5), atol=1e-5)


def test_autoencoder_reconstructs_input_shape():
    ae = ScanAutoencoder(EncoderConfig(size=32, widths=(8, 16, 32, 64)))
    with torch.no_grad():
        y = ae(torch.rand(2, 1, 32, 32))
    assert y.shape == (2, 1, 32, 32) and float(y.min()) >= 0 and float(y.max()) <= 1


def _tiny_images(n=16, size=32):
    from fprepro.localization.dataset import render
    rng = np.random.default_rng(0)
    a = np.linspace(0, 2 * np.pi, 360, endpoint=False)
    r = np.stack([rng.uniform(5, 20) / np.maximum(np.abs(np.cos(a)), np.abs(np.sin(a)) * rng.uniform(0.5, 2))
                  for _ in range(n)])
    return torch.from_numpy(render(r, 1e3, None, size))[:, None]


def test_few_autoencoder_steps_lower_the_l1_loss():
    torch.manual_seed(0)
    x = _tiny_images()
    ae = ScanAutoencoder(EncoderConfig(size=32, widths=(8, 16, 32, 64)))
    opt = torch.optim.Adam(ae.parameters(), 3e-3)
    first = float(l1_reconstruction_loss(ae, x))
    for _ in range(15):
        loss = l1_reconstruction_loss(ae, x)
        opt.zero_grad()
        loss.backward()
        opt.step()
    ae.eval()
    assert float(l1_reconstruction_loss(ae, x)) < 0.8 * first


def test_few_contrastive_steps_lower_the_info_nce_loss():
    torch.manual_seed(0)
    x = _tiny_images(8)
    views = torch.cat([x, torch.flip(x, dims=[2, 3])])          # a positive = the scan turned by 180 degrees
    neg = torch.ones(16, 16, dtype=torch.bool)
    enc = ScanEncoder(EncoderConfig(size=32, widths=(8, 16, 32, 64)))
    opt = torch.optim.Adam(enc.parameters(), 3e-3)
    first = float(info_nce(enc(views), neg, 0.1))
    for _ in range(15):
        loss = info_nce(enc(views), neg, 0.1)
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert float(info_nce(enc(views), neg, 0.1)) < 0.7 * first
