import numpy as np
import pytest

from shapeball_env.models.skin import Skin, interpolation_matrix


@pytest.mark.parametrize("method", ["catmull-rom", "bilinear"])
def test_weights_sum_to_one_so_a_flat_surface_stays_flat(method):
    m = interpolation_matrix(10, np.linspace(0, 10, 61), method)
    np.testing.assert_allclose(m.sum(axis=1), 1.0, atol=1e-12)
    skin = Skin(10, 10, 6, method)
    np.testing.assert_allclose(skin.vertices_mm(np.full((10, 10), 7.0)), 7.0, atol=1e-12)


@pytest.mark.parametrize("method", ["catmull-rom", "bilinear"])
def test_interpolation_passes_through_actuator_centres_and_is_exact_on_interior_planes(method):
    skin = Skin(10, 10, 4, method)
    h = np.add.outer(2.0 * np.arange(10), 0.5 * np.arange(10))  # plane in actuator index
    assert skin.height_at_mm(h, 3.5, 6.5) == pytest.approx(h[3, 6])
    # between interior centres a plane is reproduced exactly (both methods are linear-exact)
    assert skin.height_at_mm(h, 4.8, 5.3) == pytest.approx(2.0 * 4.3 + 0.5 * 4.8)


def test_catmull_rom_is_smoother_than_bilinear_under_a_single_bump():
    h = np.zeros((10, 10))
    h[5, 5] = 10.0
    cr, bl = Skin(10, 10, 6, "catmull-rom"), Skin(10, 10, 6, "bilinear")
    # bilinear has a kink at the centre: one-sided slopes differ in sign and magnitude equally;
    # Catmull-Rom has zero slope at the peak (smooth top)
    x = 5.5
    d = 1e-3
    assert abs(cr.height_at_mm(h, x + d, 5.5) - cr.height_at_mm(h, x - d, 5.5)) < 1e-3
    assert abs(bl.height_at_mm(h, x + d, 5.5) - bl.height_at_mm(h, x, 5.5)) > 5e-3


def test_vertex_grid_spans_the_surface():
    skin = Skin(10, 8, 6)
    assert skin.shape == (61, 49)
    assert skin.x_px[0] == 0 and skin.x_px[-1] == 10 and skin.y_px[-1] == 8
