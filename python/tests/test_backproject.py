"""shellrt.backproject: the adjoint of shellrt.trace's exact path integrals, one ray's lengths,
and its errors."""

import numpy as np
import pytest

import shellrt

SPACING = (1.5, 1.25, 2.0)
ORIGIN = (-9.0, -7.0, -6.0)


def rays_through(n, seed):
    rng = np.random.default_rng(seed)
    low, high = np.array([-9.0, -7.0, -6.0]), np.array([6.0, 3.0, 7.0])
    target = low + (high - low) * rng.random((n, 3))
    direction = rng.normal(size=(n, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    rays = np.zeros((n, 8))
    rays[:, :3] = target - 30 * direction
    rays[:, 3:6] = 60 * direction
    rays[:, 7] = 1.0
    # Rays on float32's lattice, so that trace (float32 rays) and backproject see the same rays.
    return rays.astype(np.float32).astype(np.float64)


def test_backproject_is_the_adjoint_of_trace():
    rng = np.random.default_rng(3)
    x = rng.integers(0, 50, size=(7, 9, 11)).astype(np.float32)
    rays = rays_through(400, 4)
    y = rng.normal(size=400)
    ax = shellrt.trace(shellrt.Volume(x, SPACING, ORIGIN), rays.astype(np.float32),
                       structure="dda", hu_conversion="none").astype(np.float64)
    aty = shellrt.backproject(rays, y, x.shape, SPACING, ORIGIN)
    assert aty.shape == x.shape and aty.dtype == np.float64
    left, right = float(ax @ y), float((x * aty).sum())
    # trace returns float32 integrals: agreement to float rounding of each term.
    assert abs(left - right) <= 1e-6 * float(np.abs(ax * y).sum())


def test_one_ray_puts_its_length_in_the_voxels_it_crosses():
    ray = np.array([[-20.0, -1.0, 0.3, 40.0, 0.0, 0.0, 0.0, 1.0]])  # along x, inside one row
    out = shellrt.backproject(ray, [2.0], (7, 9, 11), SPACING, ORIGIN)
    # Through 11 voxels of 1.5 mm: 16.5 mm in all, weight 2.
    assert out.sum() == pytest.approx(2 * 11 * 1.5, rel=1e-12)
    assert np.count_nonzero(out) == 11


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="weights for"):
        shellrt.backproject(rays_through(3, 1), [1.0, 2.0], (2, 2, 2))
    with pytest.raises(ValueError, match=r"\(N, 8\)"):
        shellrt.backproject(np.zeros((3, 6)), np.ones(3), (2, 2, 2))
    with pytest.raises(ValueError, match="shape"):
        shellrt.backproject(rays_through(3, 1), np.ones(3), (2, 2))
    with pytest.raises(ValueError, match="invalid"):
        shellrt.backproject(np.full((1, 8), np.nan), [1.0], (2, 2, 2))
