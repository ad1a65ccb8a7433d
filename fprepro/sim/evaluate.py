"""The evaluator's view of perception (paper III-B.2 against III-A.2): outer boundary vs floorplan.

The outer boundary (metres, sensor frame) is compared with the floorplan's
virtual scan (:func:`fprepro.floorplan.raycast.virtual_scans`) cast from the
robot's *true* pose, converted to the floorplan frame with the *true* scale,
its beams turned with the true heading so that beam ``i`` of both scans points
the same way, and its ranges turned back into metres with the true scale.
Both scans then share the sensor's XY position, heading, beam layout and unit,
and :func:`fprepro.scan.scan_iou` compares their free areas.  The floorplan
shows walls only, and the world's walls are the floorplan's obstacles at the
true scale, so a perfect outer boundary scores near 1; what the clutter hides
and the angle binning cost it is what the IoU measures.  Only the simulator and
the evaluator may do this: the true scale is ground truth.
"""
from __future__ import annotations

import numpy as np

from fprepro.floorplan.io import Floorplan
from fprepro.floorplan.raycast import virtual_scans
from fprepro.geometry import Pose2D, pose_meters_to_pixels
from fprepro.scan import Scan, scan_iou
from fprepro.sim.observation import GroundTruth

ORIGIN = Pose2D(0.0, 0.0, 0.0)


def floorplan_scan_at_truth(plan: Floorplan, truth: GroundTruth, beams: int, clearance=None) -> Scan:
    """The floorplan's virtual scan at the true pose, in metres, in the sensor's heading frame."""
    px = pose_meters_to_pixels(truth.pose, truth.meters_per_pixel)
    scan = virtual_scans(plan.free, np.array([[px.x, px.y]]), beams, clearance=clearance,
                         headings=np.array([px.theta]))[0]
    return scan.scaled(truth.meters_per_pixel, "m")


def iou_with_floorplan(scan_m: Scan, plan: Floorplan, truth: GroundTruth, clearance=None) -> float:
    """IoU of a robot scan (metres, sensor frame) with the floorplan's virtual scan at the true pose."""
    return scan_iou(scan_m, ORIGIN, floorplan_scan_at_truth(plan, truth, scan_m.beams, clearance), ORIGIN)
