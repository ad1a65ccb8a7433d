"""``python -m fprepro run`` on a user's plan (issue 20): the goals a plan offers, the route band, the refusal."""
import json

import cv2
import numpy as np
import pytest

from fprepro.experiments.user_plan import BAND_M, route_band
from helpers import cli_main, run_cli


def _flat(path, scale_px: int = 1):
    """Three rooms over a corridor, door gaps (the shape check-contracts draws), ``scale_px`` times larger."""
    k = scale_px
    img = np.full((300 * k, 420 * k), 255, np.uint8)
    cv2.rectangle(img, (10 * k, 10 * k), (410 * k, 290 * k), 0, 4 * k)
    for x in (150, 280):
        cv2.line(img, (x * k, 10 * k), (x * k, 200 * k), 0, 4 * k)
    cv2.line(img, (10 * k, 200 * k), (410 * k, 200 * k), 0, 4 * k)
    for x in (60, 200, 330):
        cv2.line(img, (x * k, 200 * k), ((x + 40) * k, 200 * k), 255, 6 * k)
    cv2.imwrite(str(path), img)
    return path


@pytest.mark.parametrize("extent_m, band", [(30.0, BAND_M), (14.3, (5.0, 12.0)), (6.0, (2.1, 6.0)),
                                             (2.0, (1.0, 2.0)), (0.5, (1.0, 0.5))])
def test_the_route_band_is_5_to_12_m_shrunk_with_the_plans_free_extent(extent_m, band):
    free = np.zeros((50, 90), bool)
    free[5:35, 10:50] = True                       # 30 x 40 px free: a 50 px diagonal
    b = route_band(free, extent_m / 50.0)
    assert b.extent_m == pytest.approx(extent_m)
    assert (b.min_m, b.max_m) == pytest.approx(band)


def test_run_refuses_a_plan_without_a_route_and_writes_nothing(tmp_path):
    plan = _flat(tmp_path / "flat.png")
    out = tmp_path / "runs" / "tiny"
    p = cli_main("run", "--floorplan", plan, "--meters-per-pixel", "0.004", "--goals", "2", "--out", out)
    lines = (p.stdout + p.stderr).strip().splitlines()
    assert p.returncode == 2 and len(lines) == 1 and "Traceback" not in p.stderr, p.stderr
    assert "no route" in lines[0] and "--meters-per-pixel" in lines[0], lines
    assert not out.exists() and list((tmp_path / "runs").iterdir()) == []


def test_run_navigates_the_goals_a_small_plan_offers_and_says_how_many(tmp_path):
    # the flat at 0.024 m/px (10 x 7 m, band 4.0-11.6 m), seed 2: the seeded chain finds one route of the four asked
    plan = _flat(tmp_path / "flat.png")
    out = tmp_path / "run"
    p = run_cli("run", "--floorplan", plan, "--meters-per-pixel", "0.024", "--goals", "4", "--seed", "2", "--out", out)
    assert p.returncode == 0, p.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["goals_asked"] == 4 and 1 <= s["goals_run"] < 4 and len(s["routes"]) == s["goals_run"], s
    assert f"{s['goals_run']} of the 4 goals" in s["goals_note"] and "note:" in p.stderr
    assert s["route_band_m"] == pytest.approx([4.043, 11.551], abs=1e-3)
    assert (out / "report.html").is_file() and "goals_run" in (out / "report.html").read_text()
