"""Figures of paper III-C.1 and IV-B.1: training pairs, corruptions, training curves, Fig. 10(a) and 10(b)."""
from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from fprepro.localization.dataset import PlanScans, render
from fprepro.plotting import bare



def draw_pairs(free: np.ndarray, ps: PlanScans, show: list[tuple[str, tuple[int, int]]], size: int = 64):
    """Pair poses over the plan and the two scan images of each pair (labelled positive/negative)."""
    fig, axes = plt.subplots(2, 5, figsize=(17, 6.5), gridspec_kw={"width_ratios": [2, 1, 1, 1, 1]})
    for ax in axes[:, 0]:
        ax.imshow(free, cmap="gray")
    for k, (kind, (i, j)) in enumerate(show):
        row, col = k // 2, 1 + 2 * (k % 2)
        axes[row, 0].plot(*ps.xy[[i, j]].T, "o-", color="tab:green" if kind == "positive" else "tab:red")
        ims = render(ps.ranges[[i, j]], ps.max_range, None, size)
        for t, ax in enumerate(axes[row, col:col + 2]):
            ax.imshow(ims[t], cmap="gray")
            bare(ax)
        axes[row, col].set_title(f"{kind}: IoU {ps.iou[i, j]:.2f}")
    axes[0, 0].set_title("pair poses (green positive, red negative)")
    fig.tight_layout()
    return fig


def draw_corruptions(clean: np.ndarray, noisy: np.ndarray):
    """Clean virtual-scan images (top) and the same places corrupted (bottom)."""
    n = len(clean)
    fig, axes = plt.subplots(2, n, figsize=(14, 5))
    for i in range(n):
        axes[0, i].imshow(clean[i], cmap="gray")
        axes[1, i].imshow(noisy[i], cmap="gray")
        for ax in axes[:, i]:
            bare(ax)
    axes[0, 0].set_ylabel("virtual scan")
    axes[1, 0].set_ylabel("corrupted")
    fig.tight_layout()
    return fig


def draw_training_curves(card: dict):
    """InfoNCE per contrastive epoch and the validation AUC / proxy top-10 of the shipped encoder's card."""
    hist = [h for h in card["history"] if h["stage"] == "contrastive"]
    fig, ax = plt.subplots(1, 2, figsize=(11, 3.5))
    ax[0].plot([h["loss"] for h in hist], "o-")
    ax[0].set_xlabel("contrastive epoch")
    ax[0].set_ylabel("InfoNCE")
    ax[1].plot([h["val"]["auc"] for h in hist], "o-", label="pair AUC")
    ax[1].plot([h["val"]["proxy_top10"] for h in hist], "s-", label="proxy top-10")
    ax[1].set_xlabel("contrastive epoch")
    ax[1].legend()
    ax[1].set_title("validation plans")
    fig.tight_layout()
    return fig


def draw_similarity_histograms(sims: dict[str, tuple[np.ndarray, np.ndarray]], aucs: dict[str, float]):
    """Fig. 10(a): cosine similarity of positive and negative pairs, one panel per scene."""
    fig, axes = plt.subplots(1, len(sims), figsize=(5 * len(sims), 3.8), squeeze=False)
    for ax, (name, (pos, neg)) in zip(axes[0], sims.items()):
        ax.hist(neg, bins=40, range=(-1, 1), density=True, alpha=0.6, color="tab:red", label="negative (IoU<0.5)")
        ax.hist(pos, bins=40, range=(-1, 1), density=True, alpha=0.6, color="tab:green", label="positive (IoU>0.75)")
        ax.set_title(f"{name}: AUC {aucs[name]:.3f}")
        ax.set_xlabel("cosine similarity")
    axes[0, 0].legend(fontsize=8)
    fig.tight_layout()
    return fig


def draw_node_regions(ax, free: np.ndarray, node_xy: np.ndarray, ref_xy: np.ndarray, owner: np.ndarray, name: str):
    """Every node (large) and its region references (small), one colour per region."""
    ax.imshow(free, cmap="gray")
    ax.scatter(*ref_xy.T, c=owner % 10, cmap="tab10", s=5)
    ax.scatter(*node_xy.T, c=np.arange(len(node_xy)) % 10, cmap="tab10", s=60, edgecolors="k", marker="o")
    ax.set_title(f"{name}: {len(node_xy)} FTG nodes, {len(ref_xy)} region references")
    bare(ax)


def draw_topk(ax, curves: dict[str, dict], nodes_only: dict[str, dict], paper_k10: float = 0.9):
    """Fig. 10(b): top-K accuracy per scene, node regions (solid) and one scan per node (dashed)."""
    for j, (name, r) in enumerate(curves.items()):
        k = np.arange(1, len(r["topk"]) + 1)
        ax.plot(k, r["topk"], "o-", ms=3, color=f"C{j}", label=f"{name} ({r['nodes']} nodes), regions")
        ax.plot(k, nodes_only[name]["topk"], "--", color=f"C{j}", label=f"{name}, one scan per node (paper)")
    ax.plot([10], [paper_k10], "k*", ms=12, label=f"paper: ~{paper_k10} at K=10")
    ax.set_xlabel("K")
    ax.set_ylabel("top-K accuracy")
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
