"""Retrieval (paper III-C.1, Fig. 10) and the shipped encoder: known answers."""
import json

import numpy as np
import pytest
import torch

from fprepro.errors import FpreproError
from helpers import cli_main, run_cli
from fprepro.floorplan.generator import generated_plans
from fprepro.floorplan.interpreter import interpret
from fprepro.geometry import Pose2D
from fprepro.localization.dataset import DatasetConfig, corrupt_ranges, plan_scans
from fprepro.eval.retrieval import topk_hits
from fprepro.localization.encoder import CARD, WEIGHTS, load_encoder
from fprepro.localization.retrieval import NodeIndex, add_node_embeddings, retrieve
from fprepro.paths import file_sha256 as sha256
from fprepro.stages import SceneEncoder
from fprepro.scan import Scan, scan_iou


@pytest.fixture(scope="module")
def encoder():
    return load_encoder()


@pytest.fixture(scope="module")
def plan_and_graph():
    plan = generated_plans([4242])[0]           # a plan no training run uses
    return plan, interpret(plan)


def test_shipped_weights_match_their_card():
    card = json.loads(CARD.read_text())
    assert sha256(WEIGHTS) == card["sha256"]
    assert WEIGHTS.stat().st_size <= 20 * 2 ** 20
    state = torch.load(WEIGHTS, weights_only=True)
    assert all(isinstance(v, torch.Tensor) for v in state.values())
    for scene in ("hm3d_1", "hm3d_5", "hm3d_9"):
        assert scene not in card["train_config"]["dataset"]["train_hm3d"]


def test_corrupt_or_missing_weights_are_a_clear_error(tmp_path):
    bad = tmp_path / "encoder.pt"
    bad.write_bytes(WEIGHTS.read_bytes()[:-10] + b"0123456789")
    (tmp_path / "encoder_card.json").write_text(CARD.read_text())
    with pytest.raises(FpreproError, match="corrupt"):
        load_encoder(bad)
    with pytest.raises(FpreproError, match="missing"):
        load_encoder(tmp_path / "nope.pt")


def test_node_retrieves_itself_at_k1(encoder, plan_and_graph):
    plan, it = plan_and_graph
    assert isinstance(encoder, SceneEncoder)
    emb = add_node_embeddings(it.graph, plan.free, encoder)
    assert emb.shape == (it.graph.number_of_nodes(), 128)
    assert np.allclose(np.linalg.norm(emb, axis=1), 1, atol=1e-5)
    assert all("f_learn" in d for _, d in it.graph.nodes(data=True))
    scans = it.scans()
    for node in list(it.graph.nodes)[:: max(1, it.graph.number_of_nodes() // 8)]:
        i = list(it.graph.nodes).index(node)
        top = retrieve(it.graph, scans[i], encoder, k=3)
        assert top[0][0] == node and top[0][1] == pytest.approx(1.0, abs=1e-4)
        assert top[0][1] >= top[1][1] >= top[2][1]


def test_topk_hit_counts_rank_of_closest_node():
    idx = NodeIndex([0, 1, 2], np.array([[0.0, 0], [10, 0], [20, 0]]), np.eye(3, dtype=np.float32))
    q = np.array([[0.1, 0.9, 0.0], [0.0, 0.2, 0.9]], np.float32)
    hits = topk_hits(idx, q, np.array([[1.0, 0.0], [19.0, 0.0]]), 3)
    # query 0: closest node 0 ranks 2nd; query 1: closest node 2 ranks 1st
    assert hits.tolist() == [[False, True, True], [True, True, True]]


def test_pair_iou_matches_scan_iou():
    plan = generated_plans([4243])[0]
    ps = plan_scans(plan, 40, np.random.default_rng(1), DatasetConfig())
    rng = np.random.default_rng(2)
    for i, j in rng.integers(0, 40, (12, 2)):
        ref = scan_iou(Scan(ps.ranges[i], ps.max_range), Pose2D(*ps.xy[i], 0.0),
                       Scan(ps.ranges[j], ps.max_range), Pose2D(*ps.xy[j], 0.0))
        assert ps.iou[i, j] == pytest.approx(ref, abs=0.03)
    assert np.allclose(np.diag(ps.iou), 1.0)
    lab = ps.labels(DatasetConfig())
    assert ((lab == 1) <= (ps.iou > 0.75)).all() and ((lab == 0) == (ps.iou < 0.5)).all()


def test_corruptions_are_seeded_and_shorten_or_scale():
    r = np.full((4, 360), 50.0)
    a = corrupt_ranges(r, 1000.0, np.random.default_rng(5))
    b = corrupt_ranges(r, 1000.0, np.random.default_rng(5))
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    ranges, hit, cmax = a
    assert ranges.shape == (4, 360) and (ranges <= cmax[:, None] + 1e-9).all()
    scale = ranges.max(1) / 50.0
    assert (scale > 0.5 * 0.6 * 0.95).all() and (scale < 2.0 * 1.05 * 1.05).all()


def test_node_regions_lie_in_their_nodes_regions(plan_and_graph):
    from scipy.spatial import cKDTree
    from fprepro.floorplan.io import clearance
    from fprepro.localization.retrieval import node_positions, node_regions
    plan, it = plan_and_graph
    _, xy = node_positions(it.graph)
    pts, owner = node_regions(plan.free, xy, 6)
    assert len(pts) == len(owner) and np.all(np.diff(owner) >= 0)
    assert np.bincount(owner, minlength=len(xy)).max() <= 6
    r, c = np.floor(pts[:, 1]).astype(int), np.floor(pts[:, 0]).astype(int)
    assert plan.free[r, c].all() and (clearance(plan.free)[r, c] >= 2).all()
    nearest = cKDTree(xy).query(pts)[0]                             # the closest node owns each reference
    assert np.allclose(np.linalg.norm(pts - xy[owner], axis=1), nearest)
    for i in np.unique(owner):                                      # farthest-point: spread, node not repeated
        p = pts[owner == i]
        assert np.linalg.norm(p - xy[i], axis=1).min() > 1.0
    again = node_regions(plan.free, xy, 6)
    assert np.array_equal(again[0], pts) and np.array_equal(again[1], owner)
    assert node_regions(plan.free, xy, 0)[0].shape == (0, 2)


def test_region_score_is_the_best_reference_of_a_node():
    emb = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [0.6, 0.8, 0]], np.float32)
    idx = NodeIndex([7, 8], np.array([[0.0, 0], [10, 0]]), emb, owner=np.array([0, 0, 1, 1]))
    s = idx.scores(np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], np.float32))
    assert np.allclose(s, [[1.0, 0.8], [0.0, 1.0]])
    top, score = idx.rank(np.array([0.0, 0.6, 0.8], np.float32), 2)
    assert top[0].tolist() == [1, 0] and np.allclose(score[0], [0.8, 0.6])


def test_region_embeddings_on_the_graph_and_self_retrieval(encoder, plan_and_graph):
    plan, it = plan_and_graph
    add_node_embeddings(it.graph, plan.free, encoder, region_samples=4)
    data = list(it.graph.nodes(data=True))
    assert all(d["f_region"].shape == (len(d["region_xy"]), 128) and len(d["region_xy"]) <= 4 for _, d in data)
    index = NodeIndex.from_graph(it.graph)
    assert len(index.embeddings) == len(data) + sum(len(d["region_xy"]) for _, d in data)
    scans = it.scans()
    for i in range(0, len(data), max(1, len(data) // 6)):
        top = retrieve(it.graph, scans[i], encoder, k=1)
        assert top[0][0] == data[i][0] and top[0][1] == pytest.approx(1.0, abs=1e-4)
    add_node_embeddings(it.graph, plan.free, encoder)               # back to one scan per node
    assert not any("f_region" in d for _, d in it.graph.nodes(data=True))


def test_eval_retrieval_cli_json_and_bad_arguments(tmp_path):
    import cv2
    path = tmp_path / "plan.png"
    cv2.imwrite(str(path), generated_plans([4244])[0].image())
    p = run_cli("eval-retrieval", "--floorplan", path, "--queries", "20", "--region-samples", "4", "--json")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert {"queries", "nodes", "top1", "top5", "top10"} <= set(out) and out["queries"] == 20
    assert 0 <= out["top1"] <= out["top5"] <= out["top10"] <= 1
    for bad in (["--region-samples", "-1"], ["--queries", "0"]):
        p = cli_main("eval-retrieval", "--floorplan", path, *bad)
        assert p.returncode == 2 and p.stderr.count("\n") == 1, p.stderr
    p = cli_main("eval-retrieval", "--floorplan", tmp_path / "missing.png")
    assert p.returncode == 2 and "missing.png" in p.stderr


def test_pair_similarities_label_pairs_by_iou(encoder, plan_and_graph):
    from fprepro.eval.retrieval import world_pair_similarities
    from fprepro.localization.dataset import sample_free_points, scans_at
    plan, _ = plan_and_graph
    xy = sample_free_points(plan.free, 30, np.random.default_rng(3))
    ps = scans_at(plan, xy, DatasetConfig())
    own = [Scan(r, ps.max_range) for r in ps.ranges]               # observations = the clean scans themselves
    pos, neg = world_pair_similarities(plan, xy, own, encoder)
    lab = ps.labels(DatasetConfig())
    assert pos.size == (lab == 1).sum() >= 30 and neg.size == (lab == 0).sum() > 0
    assert (np.isclose(pos, 1.0, atol=1e-4)).sum() >= 30             # every scan against itself
    assert pos.mean() > neg.mean()
