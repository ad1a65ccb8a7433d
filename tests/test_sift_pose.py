"""SIFT pose estimation (paper III-C.2): known similarities recovered, pose composition, validity test."""
import networkx as nx
import numpy as np
import pytest

from fprepro.errors import FpreproError
from fprepro.floorplan.hm3d import load_hm3d
from fprepro.floorplan.raycast import virtual_scans
from fprepro.geometry import Similarity2D, wrap_angle
from fprepro.localization.sift_pose import (ScanFeatures, SiftConfig, SiftPoseEstimator, add_sift_features,
                                            image_iou, match_features, node_candidates, robot_pose,
                                            scan_features, unit_similarity)
from fprepro.scan import Scan
from fprepro.stages import Candidate, PoseEstimator

P = np.array([334.5, 323.5])         # hm3d_1: middle of a large room (clearance ~60 px)
FAR = np.array([730.5, 486.5])       # hm3d_1: another room, ~430 px away
OFFSET = np.array([6.0, -4.0])       # px
THETA = np.radians(25.0)
PPM = 40.0                           # floorplan px per metre (0.025 m/px, hm3d_1's true scale)


@pytest.fixture(scope="module")
def free():
    return load_hm3d("hm3d_1").free


def observation(free, xy, theta=THETA, ppm=PPM):
    """A clean virtual scan at ``xy`` with heading ``theta``, in metres at ``ppm`` px/m."""
    return virtual_scans(free, np.array([xy]), 360, headings=np.array([theta]))[0].scaled(1.0 / ppm, "m")


def reference(free, xy):
    return virtual_scans(free, np.array([xy]), 360)[0]


@pytest.mark.parametrize("factor, unit, scale", [(1.0 / PPM, "m", PPM), (1.3, "px", 1.0 / 1.3)])
def test_known_similarity_recovered(free, factor, unit, scale):
    # observation = the reference place seen from P + OFFSET, turned by THETA, ranges scaled by `factor`:
    # H(ref <- obs) = Similarity2D(1/factor, THETA, OFFSET)
    obs = virtual_scans(free, np.array([P + OFFSET]), 360, headings=np.array([THETA]))[0].scaled(factor, unit)
    est = SiftPoseEstimator(SiftConfig(image_size=256))
    fo, fr = est.features(obs), est.features(reference(free, P))
    h_img, inliers, iou = est.match(fo, fr)
    assert h_img is not None and inliers >= 4
    h = unit_similarity(h_img, fo, fr)
    assert abs(h.scale / scale - 1) < 0.02, f"scale {h.scale:.4f} vs {scale:.4f}: tolerance 2 %"
    assert abs(np.degrees(wrap_angle(h.rotation - THETA))) < 2.0, f"rotation {np.degrees(h.rotation):.2f} deg"
    assert np.linalg.norm(np.array(h.translation) - OFFSET) < 2.0, f"translation {h.translation}: tolerance 2 px"
    pose, ppm = robot_pose(P, h)
    assert np.hypot(pose.x - P[0] - OFFSET[0], pose.y - P[1] - OFFSET[1]) < 2.0
    assert abs(np.degrees(wrap_angle(pose.theta - THETA))) < 2.0
    assert ppm == pytest.approx(scale, rel=0.02)
    assert iou >= est.config.iou_threshold


def test_robot_pose_composition():
    # node at (100, 50); observation metres -> node pixels: 40 px/m, turned 90 deg, shifted (3, 4) px
    pose, ppm = robot_pose(np.array([100.0, 50.0]), Similarity2D(40.0, np.pi / 2, (3.0, 4.0)))
    assert (pose.x, pose.y) == pytest.approx((103.0, 54.0))
    assert pose.theta == pytest.approx(np.pi / 2)
    assert ppm == pytest.approx(40.0)


def test_unit_similarity_undoes_image_normalisation():
    def feat(ppu, size=128):
        return ScanFeatures(np.zeros((size, size), np.float32), ppu, "m", np.zeros((0, 2), np.float32),
                            np.zeros((0, 128), np.float32))
    # identity between the images: obs at 10 image px per m, ref at 2 image px per px -> 5 ref px per m
    h = unit_similarity(Similarity2D(1.0, 0.0, (0.0, 0.0)), feat(10.0), feat(2.0))
    assert (h.scale, h.rotation) == pytest.approx((5.0, 0.0))
    assert h.translation == pytest.approx((0.0, 0.0), abs=1e-9)
    # an image shift of (4, -6) image px is (2, -3) reference px; a rotation about the image centre
    # is a rotation about the scan origin
    h = unit_similarity(Similarity2D(1.0, 0.0, (68.0, 58.0)).compose(Similarity2D(1.0, 0.3, (0.0, 0.0)))
                        .compose(Similarity2D(1.0, 0.0, (-64.0, -64.0))), feat(10.0), feat(2.0))
    assert (h.scale, h.rotation) == pytest.approx((5.0, 0.3))
    assert h.translation == pytest.approx((2.0, -3.0))


def test_iou_rejects_unrelated_place(free):
    est = SiftPoseEstimator()
    fo = est.features(observation(free, P + OFFSET))
    h_true, _, iou_true = est.match(fo, est.features(reference(free, P)))
    assert h_true is not None and iou_true >= est.config.iou_threshold
    far = est.features(reference(free, FAR))
    h_far, _, iou_far = est.match(fo, far)
    assert h_far is None or iou_far < est.config.iou_threshold, f"unrelated place accepted, IoU {iou_far:.2f}"
    # the IoU test itself: the right transform against the wrong place fails it
    assert image_iou(fo, far, h_true) < est.config.iou_threshold


def test_estimator_sorted_and_valid(free):
    est = SiftPoseEstimator()
    assert isinstance(est, PoseEstimator)
    refs = [P, P + np.array([-15.0, 10.0]), FAR]
    cands = [Candidate(i, xy, reference(free, xy), 0.5) for i, xy in enumerate(refs)]
    hyps = est.estimate(observation(free, P + OFFSET), cands)
    assert hyps, "the true place gives a hypothesis"
    ious = [h.iou for h in hyps]
    assert ious == sorted(ious, reverse=True)
    assert all(i >= est.config.iou_threshold for i in ious)
    assert 2 not in [h.node for h in hyps], "the place in another room is rejected"
    best = [h for h in hyps if h.node == 0][0]
    assert np.hypot(best.pose.x - P[0] - OFFSET[0], best.pose.y - P[1] - OFFSET[1]) < 3.0
    assert best.pixels_per_meter == pytest.approx(PPM, rel=0.03)
    # deterministic, and precomputed features give the same answer
    with_feat = [Candidate(c.node, c.xy, c.scan, c.score, est.features(c.scan)) for c in cands]
    assert est.estimate(observation(free, P + OFFSET), with_feat) == hyps


def test_bad_input():
    with pytest.raises(FpreproError, match="image_size"):
        SiftConfig(image_size=16)
    blind = Scan(np.full(360, 10.0), 10.0, "m")
    with pytest.raises(FpreproError, match="no beam with a return") as err:
        SiftPoseEstimator().estimate(blind, [])
    assert "\n" not in str(err.value)


def test_match_features_needs_two_keypoints():
    one = ScanFeatures(np.zeros((64, 64), np.float32), 1.0, "px", np.zeros((1, 2), np.float32),
                       np.ones((1, 128), np.float32))
    a, b = match_features(one, one)
    assert a.shape == (0, 2) and b.shape == (0, 2)


def test_node_attributes_and_candidates(free):
    g = nx.Graph()
    g.add_node("a", x=P[0], y=P[1], clearance=60.0, region_xy=np.array([P + OFFSET, P - OFFSET]))
    g.add_node("b", x=FAR[0], y=FAR[1], clearance=30.0)
    config = SiftConfig()
    add_sift_features(g, free, config)
    d = g.nodes["a"]
    assert d["sift_uv"].shape[1] == 2 and d["sift_desc"].shape == (len(d["sift_uv"]), 128)
    assert len(d["region_sift"]) == 2 and "region_sift" not in g.nodes["b"]
    assert d["region_sift"].detected == 0                 # region features wait for a retrieval to ask
    (_, _, _, ref1), = [(c.node, c.xy, c.score, c.features) for c in node_candidates(g, [("a", 0.9, 1)])]
    eager = scan_features(reference(free, P - OFFSET), config)
    assert d["region_sift"].detected == 1 and np.array_equal(ref1.keypoints, eager.keypoints)
    assert np.array_equal(ref1.descriptors, eager.descriptors)
    fresh = scan_features(reference(free, P), config)
    assert np.array_equal(d["sift_uv"], fresh.keypoints) and d["sift_ppu"] == pytest.approx(fresh.pixels_per_unit)
    cands = node_candidates(g, [("a", 0.9), ("b", 0.1)])
    assert [c.node for c in cands] == ["a", "a", "a", "b"]
    assert np.allclose(cands[1].xy, P + OFFSET)
    assert np.array_equal(cands[0].features.image, fresh.image)
    one = node_candidates(g, [("a", 0.9, 1), ("a", 0.9, None)])
    assert np.allclose(one[0].xy, P - OFFSET) and np.allclose(one[1].xy, P)
    assert len(node_candidates(g, [("a", 0.9)], use_regions=False)) == 1
    hyps = SiftPoseEstimator(config).estimate(observation(free, P + OFFSET), cands)
    assert hyps and hyps[0].node == "a" and "b" not in [h.node for h in hyps]
    with pytest.raises(FpreproError, match="image_size"):
        node_candidates(g, [("a", 0.9)], config=SiftConfig(image_size=256))
