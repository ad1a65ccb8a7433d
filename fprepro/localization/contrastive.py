"""InfoNCE on cosine similarity (paper III-C.1, Fig. 6; van den Oord et al. [16]).

"The encoder is fine-tuned to maximize the cosine similarity between positive
pairs and minimize the cosine similarity between negative pairs ... optimized
using InfoNCE loss."  For a batch of ``2B`` unit-norm embeddings ``z`` -- view
``u`` and its designated positive ``p(u)`` (rows ``i`` and ``i + B``) -- with
cosine similarities ``s_uv = z_u . z_v`` and temperature ``tau``:

    L = 1/|U| sum_u  -log( exp(s_{u,p(u)}/tau) / ( exp(s_{u,p(u)}/tau) + sum_{v in N(u)} exp(s_uv/tau) ) )

where ``N(u)`` are the views labelled negative for ``u`` (IoU < 0.5 or another
plan).  Views that are neither the designated positive nor negative (another
positive, or an unused pair with 0.5 <= IoU <= 0.75) are left out of the
denominator, and the view itself never enters it.
"""
from __future__ import annotations

import torch


def info_nce(z: torch.Tensor, negatives: torch.Tensor, tau: float = 0.1) -> torch.Tensor:
    """InfoNCE of ``z`` ``(2B, d)`` (rows ``i`` and ``i+B`` positive) given the negative mask ``(2B, 2B)``."""
    n = z.shape[0]
    if n % 2:
        raise ValueError("info_nce needs an even number of rows: views i and i + B are positives")
    b = n // 2
    sim = z @ z.T / tau
    partner = torch.arange(n, device=z.device).roll(b)
    pos = sim[torch.arange(n), partner]
    keep = negatives.clone().bool()
    keep[torch.arange(n), partner] = True
    keep.fill_diagonal_(False)
    denom = torch.logsumexp(sim.masked_fill(~keep, float("-inf")), dim=1)
    return (denom - pos).mean()
