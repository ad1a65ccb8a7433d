"""Stages swap through their public interfaces (fprepro.stages), no patching; caches follow the code."""
import importlib
import sys
import textwrap

import networkx as nx
import numpy as np
import pytest
from skimage.morphology import skeletonize

from fprepro.errors import FpreproError
from fprepro.eval.retrieval import evaluate_retrieval
from fprepro.floorplan.generator import generated_plans
from fprepro.floorplan.gvd import DistanceMap, four_connected
from fprepro.floorplan.interpreter import InterpreterConfig, interpret
from fprepro.localization import dataset
from fprepro.paths import code_version
from fprepro.stages import GVDMethod, SceneEncoder, check_ftg


def skeleton_gvd(dm: DistanceMap) -> np.ndarray:
    """A student's GVD: plain morphological skeleton of the free space, made 4-connected."""
    return four_connected(skeletonize(dm.free), dm.free, dm.distance)


class RangeHistogram:
    """A student's encoder: histogram of log ranges over their median (rotation and scale free)."""

    dim = 24

    def embed_scans(self, scans):
        out = []
        for s in scans:
            r = np.minimum(s.ranges, s.max_range) / max(np.median(s.ranges), 1e-9)
            h, _ = np.histogram(np.log(np.maximum(r, 1e-3)), bins=self.dim, range=(-2.5, 2.5))
            h = h.astype(np.float32) + 1e-6
            out.append(h / np.linalg.norm(h))
        return np.array(out, np.float32)


def test_swapped_gvd_and_encoder_run_retrieval_end_to_end():
    plan = generated_plans([4243])[0]
    assert isinstance(skeleton_gvd, GVDMethod) and isinstance(RangeHistogram(), SceneEncoder)
    kit = interpret(plan)
    mine = interpret(plan, InterpreterConfig(gvd=skeleton_gvd))
    assert not np.array_equal(kit.ftg.gvd, mine.ftg.gvd), "the swapped GVD must actually be used"
    check_ftg(mine.graph)
    assert mine.graph.number_of_nodes() >= 3 and nx.is_connected(mine.graph)
    r = evaluate_retrieval(plan.free, mine.graph, RangeHistogram(), queries=40, seed=1, kmax=10, region_samples=4)
    assert r["nodes"] == mine.graph.number_of_nodes() and r["queries"] == 40
    assert 0.0 <= r["top1"] <= r["top5"] <= r["top10"] <= 1.0
    assert r["top10"] > min(1.0, 10 / r["nodes"]) * 0.5          # a working, if weak, descriptor


def test_check_ftg_names_what_is_missing():
    g = nx.Graph()
    g.add_node(0, x=1.0, y=2.0)
    with pytest.raises(FpreproError, match="clearance"):
        check_ftg(g)
    g.nodes[0]["clearance"] = 3.0
    g.add_node(1, x=4.0, y=2.0, clearance=1.0)
    g.add_edge(0, 1, length=3.0)
    with pytest.raises(FpreproError, match="polyline"):
        check_ftg(g)
    g.edges[0, 1]["polyline"] = []
    assert check_ftg(g) is g
    with pytest.raises(FpreproError, match="networkx"):
        check_ftg({"nodes": []})


def test_a_gvd_method_of_the_wrong_shape_is_refused():
    plan = generated_plans([4243])[0]
    with pytest.raises(FpreproError, match="GVD method"):
        interpret(plan, InterpreterConfig(gvd=lambda dm: np.zeros((3, 3), bool)))


def test_an_edited_generating_function_changes_the_cache_key(tmp_path, monkeypatch):
    mod = tmp_path / "student_raycast.py"
    mod.write_text(textwrap.dedent('''
        def cast(x):
            return x + 1
    '''))
    monkeypatch.syspath_prepend(str(tmp_path))
    m = importlib.import_module("student_raycast")
    before = code_version(m.cast)
    mod.write_text(textwrap.dedent('''
        def cast(x):
            return x + 2
    '''))
    m = importlib.reload(m)
    assert code_version(m.cast) != before
    sys.modules.pop("student_raycast", None)
    # the dataset key covers the code of every module that makes the scans
    key = dataset.dataset_key(dataset.DatasetConfig())
    monkeypatch.setattr(dataset, "DATASET_SOURCES", dataset.DATASET_SOURCES + (m,))
    assert dataset.dataset_key(dataset.DatasetConfig()) != key
