"""The compiled distance transform (fprepro/clearance.py) against scipy's, its reference: the same
clearance bit for bit on known answers, random grids and the local planner's real obstacle windows."""
import numpy as np
import pytest
from scipy.ndimage import distance_transform_edt

from fprepro.errors import FpreproError
from fprepro.clearance import distance_to_occupied


def test_one_occupied_cell_gives_the_euclidean_distance_to_it():
    occ = np.zeros((7, 9), bool)
    occ[2, 3] = True
    rows, cols = np.mgrid[0:7, 0:9]
    assert np.array_equal(distance_to_occupied(occ), np.sqrt((rows - 2.0) ** 2 + (cols - 3.0) ** 2))


@pytest.mark.parametrize("shape, density", [((1, 1), 1.0), ((1, 17), 0.1), ((23, 1), 0.1), ((50, 80), 0.001),
                                            ((64, 64), 0.05), ((200, 200), 0.02), ((97, 131), 0.5)])
def test_compiled_equals_scipy_bit_for_bit_on_random_grids(shape, density):
    rng = np.random.default_rng(sum(shape))
    for _ in range(5):
        occ = rng.random(shape) < density
        occ.flat[rng.integers(occ.size)] = True
        assert np.array_equal(distance_to_occupied(occ), distance_transform_edt(~occ))
        assert np.array_equal(distance_to_occupied(occ, "numpy"), distance_transform_edt(~occ))


def test_compiled_equals_scipy_on_walls_and_furniture_of_a_room():
    """Long straight walls (many equal distances: ties between parabolas) and a block, 0.05 m cells."""
    occ = np.zeros((200, 200), bool)
    occ[:, :3] = occ[:, -3:] = occ[:3, :] = occ[-3:, :] = True
    occ[80:120, 60:140] = True
    occ[150:152, 20:180] = True
    assert np.array_equal(distance_to_occupied(occ), distance_transform_edt(~occ))


def test_no_occupied_cell_and_other_kernels_are_refused():
    with pytest.raises(FpreproError, match="occupied cell"):
        distance_to_occupied(np.zeros((4, 4), bool))
    with pytest.raises(FpreproError, match="kernel"):
        distance_to_occupied(np.ones((4, 4), bool), "fortran")


def test_a_plans_clearance_is_scipys_on_the_padded_plan():
    """fprepro.floorplan.io.clearance (the FTG's, the worlds' and the wall caster's) on a shipped plan."""
    from fprepro.floorplan.io import clearance
    from fprepro.floorplan.sources import open_floorplan
    from fprepro.paths import REPO
    from fprepro.sim.config import load_environment
    free = open_floorplan(load_environment().scene("hm3d_1").source, base=REPO).free
    assert np.array_equal(clearance(free), distance_transform_edt(np.pad(free, 1))[1:-1, 1:-1])
