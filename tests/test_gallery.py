"""The gallery of plans the kit was not tuned on (fprepro.experiments.gallery): its plans, scale rule and table."""
import numpy as np
import pytest

from fprepro.errors import FpreproError
from fprepro.experiments.gallery import (HM3D_MAPS, SHEET_SEEDS, ftg_counts, gallery_markdown, gallery_plans, gallery_table,
                                  passage_scale)
from fprepro.localization.dataset import DatasetConfig
from helpers import cli_main


def test_a_corridor_of_40_px_gets_the_scale_of_a_1_05_m_passage():
    free = np.zeros((120, 400), bool)
    free[40:80, 10:390] = True                       # 40 px wide: clearance 20 px on the skeleton
    assert passage_scale(free) == pytest.approx(1.05 / 40, rel=0.03)


def test_the_gallery_holds_ten_plans_or_more_none_of_them_trained_or_evaluated_on(tmp_path):
    plans = gallery_plans("full", folder=tmp_path)
    assert len(plans) >= 10 and len({p.name for p in plans}) == len(plans)
    trained = set(DatasetConfig().train_seeds) | set(DatasetConfig().val_seeds)
    assert not trained & set(SHEET_SEEDS)
    assert not {"hm3d_1", "hm3d_5", "hm3d_9"} & set(HM3D_MAPS)
    assert all(0.02 <= p.meters_per_pixel <= 0.07 for p in plans)
    assert sum(p.kind == "CAD line drawing" for p in plans) >= 4
    assert not {p.kind for p in gallery_plans("quick", folder=tmp_path)} & {"CAD line drawing"}
    assert [p.name for p in gallery_plans("quick", ["hm3d_4"], tmp_path)] == ["hm3d_4"]
    with pytest.raises(FpreproError, match="unknown gallery plan"):
        gallery_plans("quick", ["hm3d_1"], tmp_path)


def test_the_clean_up_joins_an_architects_sheet_into_one_graph(tmp_path):
    sheet = gallery_plans("full", ["architectural_5003"], tmp_path)[0]
    counts = ftg_counts(sheet.source)
    assert counts["ftg_components_raw"] > 1 and counts["ftg_components_clean"] == 1
    assert counts["ftg_nodes_clean"] < counts["ftg_nodes_raw"]


def test_the_table_averages_its_rows_and_shows_every_plan():
    row = {"name": "p", "kind": "HM3D map", "meters_per_pixel": 0.03, "ftg_nodes_raw": 40, "ftg_nodes_clean": 30,
           "ftg_components_raw": 3, "ftg_components_clean": 1, "walls_crossed_pct": 2.5, "retrieval_top10": 0.8, "ate_m": 0.1, "rpe_m": 0.01,
           "scale_error_pct": -1.0, "global_start_frames": 12, "sr_true": 1.0, "spl_true": 0.9, "sr_estimated": 0.5,
           "spl_estimated": 0.4, "goals": 2, "seconds": 60.0}
    table = gallery_table([row, row | {"name": "q", "sr_estimated": 1.0, "scale_error_pct": 2.0}], "quick")
    assert table["average"]["sr_estimated"] == 0.75 and table["average"]["abs_scale_error_pct"] == 1.5
    md = gallery_markdown(table)
    assert table["average"]["walls_crossed_pct"] == 2.5 and "edges through walls %" in md and "| 2.5 |" in md
    assert "| p | HM3D map |" in md and "40→30" in md and "| average |" in md and "1.5 (abs)" in md


def test_the_gallery_command_refuses_an_unknown_plan_with_one_line_and_exit_2():
    p = cli_main("gallery", "--plans", "hm3d_1")
    assert p.returncode == 2 and "unknown gallery plan(s) hm3d_1" in p.stderr
    assert len([line for line in p.stderr.splitlines() if line.startswith("error:")]) == 1
