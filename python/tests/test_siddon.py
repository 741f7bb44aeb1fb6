"""A handful of rays against an independent Siddon walk written here in numpy."""

import numpy as np
import pytest

import shellrt


def siddon(values, spacing, origin, o, d, t0, t1):
    """Voxels crossed by o + t d, t in [t0, t1], and the length (mm) in each: every crossing of
    a voxel plane, sorted; each gap's midpoint names its voxel. values is (z, y, x)."""
    o, d = np.asarray(o, float), np.asarray(d, float)
    shape = np.array(values.shape[::-1])  # x, y, z
    lo = np.asarray(origin) - 0.5 * np.asarray(spacing)
    ts = [t0, t1]
    for a in range(3):
        if d[a] != 0.0:
            planes = lo[a] + spacing[a] * np.arange(shape[a] + 1)
            ts.extend((planes - o[a]) / d[a])
    ts = np.unique(np.clip(ts, t0, t1))
    voxels, lengths = [], []
    for a, b in zip(ts[:-1], ts[1:]):
        mid = o + 0.5 * (a + b) * d
        idx = np.floor((mid - lo) / spacing).astype(int)
        if np.all(idx >= 0) and np.all(idx < shape):
            voxels.append(tuple(idx))
            lengths.append((b - a) * np.linalg.norm(d))
    return voxels, np.array(lengths)


def random_rays(count, rng):
    rays = np.zeros((count, 8), dtype=np.float32)
    rays[:, :3] = rng.uniform(-200, 200, (count, 3))
    rays[:, 3:6] = rng.uniform(-40, 40, (count, 3)) - rays[:, :3]
    rays[:, 6] = rng.uniform(0.0, 0.3, count)
    rays[:, 7] = rng.uniform(1.5, 2.5, count)
    return rays


@pytest.fixture(scope="module")
def volume():
    rng = np.random.default_rng(3)
    values = rng.uniform(0.0, 2.0, (7, 9, 11)).astype(np.float32)  # z, y, x
    return shellrt.Volume(values, spacing=(3.0, 4.0, 5.0), origin=(-15.0, -16.0, -15.0))


def test_integrals_equal_siddon(volume):
    rays = random_rays(12, np.random.default_rng(11))
    for source in (volume, shellrt.Scene(volume, partitioner="bsp")):
        got = shellrt.trace(source, rays)
        for r, value in zip(rays, got):
            voxels, lengths = siddon(volume.array, volume.spacing, volume.origin, r[:3], r[3:6],
                                     r[6], r[7])
            expected = sum(volume.array[z, y, x] * l for (x, y, z), l in zip(voxels, lengths))
            assert value == pytest.approx(expected, rel=1e-5, abs=1e-5)


def test_voxel_lists_equal_siddon(volume):
    rays = random_rays(12, np.random.default_rng(5))
    got = shellrt.trace(volume, rays, query="regions")
    nx, ny, _ = volume.shape[::-1]
    for i, r in enumerate(rays):
        voxels, lengths = siddon(volume.array, volume.spacing, volume.origin, r[:3], r[3:6],
                                 r[6], r[7])
        mine = got["ray"] == i
        # A chord too short to tell from rounding is no test of the walk.
        keep = lengths > 1e-3
        expected = [x + nx * (y + ny * z) for (x, y, z), k in zip(voxels, keep) if k]
        walked = got["region"][mine]
        span = (got["t_exit"][mine] - got["t_enter"][mine]) * np.linalg.norm(r[3:6])
        assert list(walked[span > 1e-3]) == expected
        assert np.all(got["value"][mine] == volume.array.ravel()[walked])


def test_drr_pixels_equal_siddon(phantom):
    """Pixels of a view against plastimatch's geometry computed here: source = iso + sad n,
    pixel (c, r) at iso - (sid - sad) n + (c - c0) du (-plt) + (r - r0) dv (-pup)."""
    w, h, sad, sid = 16, 12, 400.0, 700.0
    size = (300.0, 240.0)
    r = shellrt.drr(phantom, sad=sad, sid=sid, resolution=(w, h), size=size,
                    normal=(1.0, -1.0, 0.0), hu_conversion="none", structure="dda")
    image = r.images[0]
    n = np.array([1.0, -1.0, 0.0]) / np.sqrt(2.0)
    vup = np.array([0.0, 0.0, 1.0])
    plt = np.cross(n, vup) / np.linalg.norm(np.cross(n, vup))
    pup = np.cross(plt, n)
    shape = np.array(phantom.shape[::-1])
    iso = np.array(phantom.origin) + 0.5 * (shape - 1) * np.array(phantom.spacing)
    source = iso + sad * n
    centre = source - sid * n
    for row, col in [(0, 0), (5, 7), (6, 8), (11, 15), (3, 12)]:
        pixel = (centre + (col - 0.5 * (w - 1)) * size[0] / w * -plt
                 + (row - 0.5 * (h - 1)) * size[1] / h * -pup)
        voxels, lengths = siddon(phantom.array, phantom.spacing, phantom.origin, source,
                                 pixel - source, 0.0, 1.0)
        expected = sum(phantom.array[z, y, x] * l for (x, y, z), l in zip(voxels, lengths))
        assert image[row, col] == pytest.approx(expected, rel=1e-4, abs=1e-2)
