"""The shared scan type and the frame conversions."""
import numpy as np
import pytest

from fprepro.errors import FpreproError
from fprepro.geometry import Pose2D, Similarity2D, meters_to_pixels, pixels_to_meters
from fprepro.scan import Scan, scan_image, scan_iou


def circle_scan(r=10.0, n=360, unit="px"):
    return Scan(np.full(n, r), 100.0, unit)


def test_similarity_inverse_and_compose():
    t = Similarity2D(2.0, 0.3, (4.0, -1.0))
    p = np.array([[1.0, 2.0], [-3.0, 0.5]])
    assert np.allclose(t.inverse().apply(t.apply(p)), p)
    assert np.allclose(t.compose(t.inverse()).matrix(), np.eye(3))


def test_unit_conversions_round_trip_and_refuse_bad_scale():
    p = np.array([[10.0, 20.0]])
    assert np.allclose(meters_to_pixels(pixels_to_meters(p, 0.05), 0.05), p)
    with pytest.raises(FpreproError):
        pixels_to_meters(p, 0.0)


def test_iou_identical_and_shifted_circles():
    a = circle_scan()
    assert scan_iou(a, Pose2D(0, 0), a, Pose2D(0, 0)) > 0.99
    # two unit... circles of radius 10 at distance 10: lens area / union area
    iou = scan_iou(a, Pose2D(0, 0), a, Pose2D(10, 0))
    r, d = 10.0, 10.0
    lens = 2 * r * r * np.arccos(d / (2 * r)) - d / 2 * np.sqrt(4 * r * r - d * d)
    assert abs(iou - lens / (2 * np.pi * r * r - lens)) < 0.03


def test_scan_image_is_scale_normalised():
    small, big = circle_scan(5.0), circle_scan(50.0, unit="m")
    a, b = scan_image(small), scan_image(big)
    assert np.abs(a.image - b.image).mean() < 0.01
    assert np.isclose(a.pixels_per_unit, 10 * b.pixels_per_unit)
