"""The package's results equal the CLI's (build/tools/shellrt) bit for bit on the same file."""

import numpy as np
import pytest

import shellrt

GEOMETRY = dict(sad=400.0, sid=700.0, resolution=(40, 32), size=(300.0, 240.0), angles=3,
                start_angle=10.0)
CLI_GEOMETRY = ["--sad", "400", "--sid", "700", "-r", "40 32", "-z", "300 240", "-a", "3",
                "--start-angle", "10"]


def cli_images(cli, tmp_path, source, *extra):
    prefix = tmp_path / "view-"
    cli("drr", source, "-O", prefix, "-t", "raw", *CLI_GEOMETRY, *extra)
    w, h = GEOMETRY["resolution"]
    return np.stack([np.fromfile(f"{prefix}{k:04d}.raw", dtype=np.float32).reshape(h, w)
                     for k in range(GEOMETRY["angles"])])


def same_bits(a, b):
    return a.shape == b.shape and np.array_equal(a.view(np.uint32), b.view(np.uint32))


@pytest.mark.parametrize("backend", [None, "scalar"])  # None: both defaults (simd)
@pytest.mark.parametrize("options", [{}, {"structure": "dda"}, {"structure": "shell"},
                                     {"tolerance": 0.02, "structure": "shell"},
                                     {"hu_conversion": "linear", "mu_water": 0.02}])
def test_drr_of_a_volume_equals_the_cli(cli, tmp_path, phantom_file, options, backend):
    if backend:
        options = {**options, "backend": backend}
    flags = []
    for key, value in options.items():
        flags += ["--" + key.replace("_", "-"), str(value)]
    if options.get("structure") == "shell" and "tolerance" not in options:
        # The planner's lossless Shell is over the BSP; the CLI's default partitioner is octree.
        flags += ["--partitioner", "bsp"]
    expected = cli_images(cli, tmp_path, phantom_file, *flags)
    got = shellrt.drr(shellrt.read_volume(phantom_file), **GEOMETRY, **options)
    assert same_bits(got.images, expected)
    if "tolerance" in options:
        assert got.measured and 0.0 < got.error_worst <= options["tolerance"]


@pytest.mark.parametrize("layout", ["compressed", "narrow"])
def test_scene_equals_the_cli(cli, tmp_path, phantom_file, layout):
    cli("build", phantom_file, "-o", tmp_path / "cli.shell", "--max-deviation", "40",
        "--layout", layout)
    scene = shellrt.Scene(shellrt.read_volume(phantom_file), max_deviation=40.0, layout=layout)
    scene.save(str(tmp_path / "py.shell"))
    assert (tmp_path / "py.shell").read_bytes() == (tmp_path / "cli.shell").read_bytes()

    loaded = shellrt.Scene.load(str(tmp_path / "cli.shell"))
    assert loaded.layout == layout and loaded.regions == scene.regions
    expected = cli_images(cli, tmp_path, tmp_path / "cli.shell")
    for s in (scene, loaded):
        got = shellrt.drr(s, **GEOMETRY)
        assert got.structure == "shell" and same_bits(got.images, expected)


def test_head_ct_equals_the_cli(cli, tmp_path, head_ct):
    expected = cli_images(cli, tmp_path, head_ct)
    got = shellrt.drr(shellrt.read_volume(head_ct), **GEOMETRY)
    assert got.note.startswith("values in HU")
    assert same_bits(got.images, expected)


def test_trace_equals_the_cli(cli, tmp_path, phantom_file):
    rng = np.random.default_rng(7)
    rays = np.zeros((200, 8), dtype=np.float32)
    rays[:, :3] = rng.uniform(-300, 300, (200, 3))
    rays[:, 3:6] = -rays[:, :3] + rng.uniform(-30, 30, (200, 3))
    rays[:, 7] = 2.0
    rays.tofile(tmp_path / "rays.bin")
    cli("build", phantom_file, "-o", tmp_path / "s.shell")
    cli("trace", tmp_path / "s.shell", "--rays", tmp_path / "rays.bin", "-o", tmp_path / "out.raw")
    expected = np.fromfile(tmp_path / "out.raw", dtype=np.float32)
    got = shellrt.trace(shellrt.Scene.load(str(tmp_path / "s.shell")), rays)
    assert same_bits(got, expected)
