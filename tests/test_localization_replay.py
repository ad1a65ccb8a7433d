"""Recorded runs and their replay (paper IV-B.2): identical data for every method, deterministic replays."""
import json

import numpy as np
import pytest

from fprepro.eval.localization import frames_to_recover, run_method
from fprepro.eval.recording import record_route
from fprepro.localization.encoder import load_encoder
from helpers import cli_main, gen_1_setup, run_cli


@pytest.fixture(scope="module")
def setup():
    return gen_1_setup()


def test_a_recording_is_cached_and_keeps_truth_apart(setup):
    rec = setup.rec
    again = record_route(rec.spec)
    assert again.key == rec.key and np.array_equal(again.robot.outer, rec.robot.outer)
    assert len(rec.robot) == 60 and rec.truth.poses_m.shape == (60, 3)
    assert not hasattr(rec.robot, "poses_m") and not hasattr(rec.robot, "meters_per_pixel")
    assert rec.route_m > 1.0


def test_replaying_twice_gives_identical_trajectories(setup):
    enc = load_encoder()
    a = run_method(setup, "ours", None, enc, seed=5)
    b = run_method(setup, "ours", None, enc, seed=5)
    assert np.array_equal(a.estimates_px, b.estimates_px)
    c = run_method(setup, "amcl", 1.0, enc, seed=5)
    d = run_method(setup, "amcl", 1.0, enc, seed=5)
    assert np.array_equal(c.estimates_px, d.estimates_px)


def test_ours_tracks_and_estimates_the_scale_it_was_never_told():
    p = run_cli("localize", "--scene", "hm3d_9", "--method", "ours", "--json")
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout.strip().splitlines()[-1])
    # the scale it was never told, within the 5 %, and the pose along the quick-profile prefix of
    # the declared hm3d_9 route (measured: ATE 0.06 m, 2.6 % scale error; the paper's average ATE is 0.41 m)
    assert abs(s["scale_estimate"] / s["scale_true"] - 1) < 0.05, s
    assert s["ate_m"] < 0.4 and s["final_error_m"] < 0.5 and s["frames_with_fit"] > 0.5 * s["frames"], s


def test_frames_to_recover_by_hand():
    err = np.array([0.1, 2.0, 3.0, 0.6, 0.4, 0.3, 0.2])
    assert frames_to_recover(err, 1) == 3            # frames 1, 2, 3 are off; from frame 4 on below 0.5 m
    assert frames_to_recover(err, 4) == 0
    assert frames_to_recover(np.array([0.1, 0.2, 0.9]), 0) is None      # still off at the end: never


def test_localize_cli_refuses_bad_input_with_one_line():
    """The success path and its JSON keys: tests/test_localize_tum.py (one AMCL run for both)."""
    for bad in (["--scene", "nope"], ["--scene", "hm3d_9", "--scale", "2"], ["--scene", "hm3d_9", "--method", "amcl",
                "--scale", "-1"], ["--floorplan", "hm3d_9"], ["--scene", "hm3d_9", "--kidnap-at", "-1"],
                ["--scene", "hm3d_9", "--recovery-alphas", "0.001", "0.1"]):
        p = cli_main("localize", *bad)
        assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1, (bad, p.stderr)


def test_batched_retrieval_of_a_recording_is_frame_by_frames(setup):
    """The replay encodes every frame's outer boundary in one batch (SceneSetup.hypotheses): the same top-K nodes
    and references as the robot's one frame at a time, scores to float rounding."""
    from fprepro.localization.localizer import ScalelessLocalizer
    loc = ScalelessLocalizer(setup.prepared, load_encoder())
    outers = [setup.rec.robot.outer_scan(i) for i in range(len(setup.rec.robot))]
    batched = loc.retrieve_all(outers)
    for outer, many in zip(outers, batched):
        one = loc.retrieve(outer)
        assert [(n, r) for n, _, r in one] == [(n, r) for n, _, r in many]
        assert np.allclose([s for _, s, _ in one], [s for _, s, _ in many], atol=1e-5)
