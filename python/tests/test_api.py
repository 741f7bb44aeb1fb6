"""The numpy conventions, the result objects, zero-copy views, DLPack and the GIL."""

import threading
import time

import numpy as np
import pytest

import shellrt


def test_array_order_is_z_y_x_with_spacing_and_origin_x_y_z():
    values = np.zeros((4, 5, 6), dtype=np.float32)  # z, y, x
    values[3, 1, 2] = 1.0
    v = shellrt.Volume(values, spacing=(2.0, 3.0, 4.0), origin=(10.0, 20.0, 30.0))
    assert v.shape == [4, 5, 6] and v.spacing == [2.0, 3.0, 4.0]
    # The voxel's centre, origin + spacing * (x, y, z), crossed along x: its value x spacing[0].
    centre = (10.0 + 2.0 * 2, 20.0 + 3.0 * 1, 30.0 + 4.0 * 3)
    rays = np.array([[-100.0, centre[1], centre[2], 1.0, 0.0, 0.0]], dtype=np.float32)
    assert shellrt.trace(v, rays)[0] == pytest.approx(2.0)
    regions = shellrt.trace(v, rays, query="regions")
    assert list(regions["region"]) == [x + 6 * (1 + 5 * 3) for x in range(6)]
    assert list(regions["value"]) == [0, 0, 1, 0, 0, 0]


def test_volume_array_is_a_view_and_dtypes_convert():
    ints = np.arange(24, dtype=np.int16).reshape(2, 3, 4)
    v = shellrt.Volume(ints)
    assert v.voxel_type == "int16" and v.array.dtype == np.float32
    assert np.array_equal(v.array, ints)
    v.array[0, 0, 0] = 7.0
    assert v.array[0, 0, 0] == 7.0
    strided = np.arange(48, dtype=np.float64).reshape(2, 4, 6)[:, ::2, ::2]
    assert np.array_equal(shellrt.Volume(strided).array, strided)


def test_hu_detection_follows_the_cli_rule(phantom):
    assert phantom.holds_hu
    assert not shellrt.Volume(np.full((2, 2, 2), 100, dtype=np.uint16)).holds_hu
    as_list = shellrt.Volume(np.array(phantom.array, dtype=np.int64))
    assert as_list.holds_hu


def test_result_and_exponential(phantom):
    r = shellrt.drr(phantom, resolution=(24, 16), angles=2, sad=400, sid=700, size=300)
    assert r.images.shape == (2, 16, 24) and r.images.dtype == np.float32
    assert r.structure in ("dda", "shell") and r.plan and r.explain
    e = shellrt.drr(phantom, resolution=(24, 16), angles=2, sad=400, sid=700, size=300,
                    exponential=True)
    assert r.images.max() > 0.0
    assert np.allclose(e.images, np.exp(-r.images), rtol=1e-6, atol=0.0)
    assert np.asarray(r).shape == (2, 16, 24)


def test_reprs_are_one_short_line(phantom):
    r = shellrt.drr(phantom, resolution=(24, 16), sad=400, sid=700, size=300)
    text = repr(r)
    assert text.startswith("DRRResult(images=<float32 (1, 16, 24)>, structure=")
    assert "\n" not in text and len(text) < 300
    assert repr(phantom).startswith("<shellrt.Volume shape (24, 40, 40), int16 from phantom, ")
    scene = shellrt.Scene(phantom, max_deviation=40.0)
    assert repr(scene).startswith(f"<shellrt.Scene shape (24, 40, 40), {scene.regions} regions")
    projector = shellrt.Projector(phantom, resolution=(24, 16), sad=400, sid=700, size=300,
                                  angles=1)
    assert repr(projector).startswith(f"<shellrt.Projector {projector.structure} over ")


def test_error_fields_are_none_where_nothing_was_measured(phantom):
    kw = dict(resolution=(24, 16), sad=400, sid=700, size=300)
    exact = shellrt.drr(phantom, structure="dda", **kw)
    assert not exact.measured
    assert exact.error_worst is None and exact.error_mean is None and exact.body_rays is None
    assert "error_worst" not in repr(exact)
    lossy = shellrt.drr(phantom, structure="shell", tolerance=0.02, **kw)
    assert lossy.measured and 0.0 < lossy.error_worst <= 0.02 and lossy.body_rays > 0


def test_tolerance_is_certified_by_default_or_checked_on_random_rays(phantom):
    kw = dict(resolution=(24, 16), sad=400, sid=700, size=300, structure="shell", tolerance=0.02)
    certified = shellrt.drr(phantom, **kw)
    assert certified.tolerance_check == "certified"
    assert 0.0 < certified.certified_bound <= 0.02
    assert 0 <= certified.retraced <= certified.retrace_candidates <= 24 * 16
    assert "certified_bound=" in repr(certified)
    sampled = shellrt.drr(phantom, tolerance_check="sampled", seed=5, **kw)
    assert sampled.tolerance_check == "sampled" and sampled.certified_bound is None
    assert sampled.measured and sampled.error_worst <= 0.02
    projector = shellrt.Projector(phantom, tolerance_check="sampled", angles=1,
                                  **{k: v for k, v in kw.items() if k != "structure"},
                                  structure="shell")
    assert projector.drr().tolerance_check == "sampled"
    with pytest.raises(ValueError, match="unknown tolerance check"):
        shellrt.drr(phantom, tolerance_check="hopeful", **kw)


def test_version_and_names():
    from importlib.metadata import version

    assert shellrt.__version__ == version("shellrt") and shellrt.__version__[0].isdigit()
    names = dir(shellrt)
    assert "drr" in names and "__version__" in names and "MU_WATER" in names
    for leaked in ("Optional", "Sequence", "Union", "annotations", "np", "dataclass"):
        assert leaked not in names


def test_rays_six_columns_mean_t_from_zero_to_infinity(phantom):
    rng = np.random.default_rng(1)
    six = np.hstack([rng.uniform(-200, 200, (50, 3)), rng.uniform(-1, 1, (50, 3))])
    eight = np.hstack([six, np.zeros((50, 1)), np.full((50, 1), np.inf)]).astype(np.float32)
    assert np.array_equal(shellrt.trace(phantom, six), shellrt.trace(phantom, eight))


class DLPackOnly:
    """An array known only through DLPack, as a torch or cupy host tensor is."""

    def __init__(self, array):
        self._array = array

    def __dlpack__(self, **kwargs):
        return self._array.__dlpack__(**kwargs)

    def __dlpack_device__(self):
        return self._array.__dlpack_device__()


def test_dlpack_inputs(phantom):
    rays = np.array([[0.0, -300.0, 0.0, 0.0, 1.0, 0.0, 0.0, 2.0]], dtype=np.float32)
    v = shellrt.Volume(DLPackOnly(np.ascontiguousarray(phantom.array)), phantom.spacing,
                       phantom.origin)
    assert np.array_equal(v.array, phantom.array)
    assert shellrt.trace(phantom, DLPackOnly(rays))[0] == shellrt.trace(phantom, rays)[0]


def test_tracing_releases_the_gil(phantom):
    done = threading.Event()
    ticks = 0

    def work():
        shellrt.drr(phantom, resolution=(256, 256), angles=8, sad=400, sid=700, size=300)
        done.set()

    worker = threading.Thread(target=work)
    start = time.perf_counter()
    worker.start()
    while not done.is_set():
        ticks += 1
        time.sleep(0.001)
    worker.join()
    # Held for the call, the GIL would have stopped this loop until the images were done.
    assert time.perf_counter() - start > 0.05 and ticks > 10


def test_backends_and_devices():
    assert shellrt.backends()[0] == "scalar"
    for d in shellrt.devices():
        assert {"index", "name", "platform", "gpu"} <= d.keys()


@pytest.mark.skipif("opencl" not in shellrt.backends(), reason="no OpenCL device")
def test_opencl_scene_matches_scalar(phantom):
    scene = shellrt.Scene(phantom)
    kw = dict(resolution=(32, 24), sad=400, sid=700, size=300)
    gpu = shellrt.drr(scene, backend="opencl", **kw).images
    cpu = shellrt.drr(scene, backend="scalar", **kw).images
    assert np.allclose(gpu, cpu, rtol=1e-4, atol=1e-4)


@pytest.mark.parametrize("backend", [
    "simd",
    pytest.param("opencl", marks=pytest.mark.skipif("opencl" not in shellrt.backends(),
                                                    reason="no OpenCL device"))])
def test_volume_drr_on_each_backend_matches_scalar(phantom, backend):
    kw = dict(resolution=(32, 24), sad=400, sid=700, size=300, angles=2)
    exact = shellrt.drr(phantom, backend="scalar", **kw).images
    got = shellrt.drr(phantom, backend=backend, **kw)
    assert got.structure == "dda"
    assert np.allclose(got.images, exact, rtol=1e-5, atol=1e-5 * exact.max())
    assert not np.array_equal(got.images, exact)  # float lanes, not the double walk
    lossy = shellrt.Projector(phantom, tolerance=0.02, structure="shell", backend=backend,
                              expected_drrs=4, **kw)
    assert lossy.backend != shellrt.Projector(phantom, backend="scalar", **kw).backend
    assert 0.0 < lossy.drr().error_worst <= 0.02


def test_scene_save_load_round_trip(tmp_path, phantom):
    scene = shellrt.Scene(phantom, partitioner="kdtree", max_deviation=30.0, layout="faces")
    scene.save(str(tmp_path / "s.shell"))
    loaded = shellrt.Scene.load(str(tmp_path / "s.shell"))
    assert (loaded.layout, loaded.regions, loaded.shape) == ("faces", scene.regions, scene.shape)
    kw = dict(resolution=(16, 16), sad=400, sid=700, size=300)
    assert np.array_equal(shellrt.drr(loaded, **kw).images, shellrt.drr(scene, **kw).images)


def test_render(tmp_path):
    mesh = tmp_path / "tetra.off"
    mesh.write_text("OFF\n4 4 0\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n"
                    "3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n")
    image = shellrt.render(str(mesh), size=(64, 48), resolution=16)
    assert image.shape == (48, 64) and image.dtype == np.uint8
    assert 0 < np.count_nonzero(image) < image.size
