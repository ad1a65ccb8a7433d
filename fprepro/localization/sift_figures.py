"""Figures of paper III-C.2 (notebook 05): Fig. 7's SIFT matches, the IoU validity test, error distributions."""
from __future__ import annotations

import cv2
import matplotlib.pyplot as plt
import numpy as np

from fprepro.geometry import Similarity2D
from fprepro.localization.sift_pose import ScanFeatures, match_features
from fprepro.plotting import bare



def inlier_mask(pts_obs: np.ndarray, pts_ref: np.ndarray, h_img: Similarity2D | None,
                threshold_px: float) -> np.ndarray:
    """Which matches the fit ``h_img`` (obs image -> ref image) maps within ``threshold_px`` of their partner."""
    if h_img is None or len(pts_obs) == 0:
        return np.zeros(len(pts_obs), bool)
    return np.linalg.norm(h_img.apply(pts_obs) - pts_ref, axis=1) <= threshold_px


def draw_matches(ax, ref: ScanFeatures, obs: ScanFeatures, h_img: Similarity2D | None, ratio: float = 0.75,
                 threshold_px: float = 3.0, titles: tuple[str, str] = ("node (virtual scan)", "observation")):
    """Fig. 7: the two scan images side by side, SIFT keypoints as red crosses, RANSAC inlier matches as red
    lines (ratio-test matches that the fit rejects: thin grey).  Returns the number of inliers drawn."""
    s = ref.size
    ax.imshow(np.hstack([ref.image, np.full((s, 2), 0.5, np.float32), obs.image]), cmap="gray", vmin=0, vmax=1)
    shift = np.array([s + 2.0, 0.0])
    ax.plot(*ref.keypoints.T, "r+", ms=6, mew=1.2)
    ax.plot(*(obs.keypoints + shift).T, "r+", ms=6, mew=1.2)
    p_obs, p_ref = match_features(obs, ref, ratio)
    keep = inlier_mask(p_obs, p_ref, h_img, threshold_px)
    for (uo, vo), (ur, vr), k in zip(p_obs + shift, p_ref, keep):
        ax.plot([ur, uo], [vr, vo], "-", color="red" if k else "0.7", lw=1.0 if k else 0.5, alpha=1.0 if k else 0.6)
    ax.set_title(f"{titles[0]}  |  {titles[1]}: {len(ref.keypoints)} and {len(obs.keypoints)} keypoints, "
                 f"{int(keep.sum())} inlier matches of {len(keep)}", fontsize=9)
    bare(ax)
    return int(keep.sum())


def draw_overlay(ax, obs: ScanFeatures, ref: ScanFeatures, h_img: Similarity2D | None, title: str):
    """The validity test: the reference image (green) and the observation warped by the fit (magenta);
    their overlap is white."""
    s = ref.size
    warped = np.zeros((s, s), np.float32) if h_img is None else cv2.warpAffine(
        obs.image, h_img.matrix()[:2].astype(np.float32), (s, s), flags=cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)
    a, b = warped > 0.5, ref.image > 0.5
    rgb = np.stack([a, b, a], axis=2).astype(np.float32) * 0.9
    ax.imshow(rgb)
    ax.set_title(title, fontsize=9)
    bare(ax)


def draw_iou_histogram(ax, iou_correct: np.ndarray, iou_wrong: np.ndarray, threshold: float,
                       labels: tuple[str, str] = ("correct fits", "wrong fits")):
    """IoU of correct and wrong fits with the acceptance threshold."""
    bins = np.linspace(0, 1, 26)
    ax.hist(iou_wrong, bins=bins, alpha=0.6, color="tab:red", label=f"{labels[1]} ({len(iou_wrong)})")
    ax.hist(iou_correct, bins=bins, alpha=0.6, color="tab:green", label=f"{labels[0]} ({len(iou_correct)})")
    ax.axvline(threshold, color="k", ls="--", label=f"threshold {threshold:.2f}")
    ax.set_xlabel("IoU of the warped observation and the node image")
    ax.set_ylabel("fits")
    ax.legend(fontsize=8)


def draw_error_cdfs(axes, errors: dict[str, dict[str, np.ndarray]],
                    columns: tuple[tuple[str, str], ...] = (("position", "position error (m)"),
                                                            ("heading", "heading error (deg)"),
                                                            ("scale", "scale error (%)"))):
    """Cumulative distributions of the errors of accepted fits, one curve per row of ``errors``
    (``{label: {column: values}}``), one panel per column."""
    for ax, (key, xlabel) in zip(axes, columns):
        for j, (label, e) in enumerate(errors.items()):
            v = np.sort(np.asarray(e[key], float))
            if v.size:
                ax.plot(v, np.arange(1, v.size + 1) / v.size, "-", color=f"C{j}", label=label)
        ax.set_xscale("log")
        ax.set_xlabel(xlabel)
        ax.set_ylim(0, 1.02)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("share of accepted fits")
    axes[0].legend(fontsize=8)


def figure_row(n: int, width: float = 4.5, height: float = 4.2):
    """A figure with ``n`` panels in a row."""
    fig, axes = plt.subplots(1, n, figsize=(width * n, height), squeeze=False)
    return fig, axes[0]
