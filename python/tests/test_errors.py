"""Bad input raises the documented exceptions with the CLI's one-line messages."""

import numpy as np
import pytest

import shellrt
from conftest import READS_FILES, require_volume_files

KW = dict(resolution=(16, 16), sad=400, sid=700, size=300)


def cli_message(cli, *args):
    p = cli(*args, check=False)
    assert p.returncode == 1
    line = p.stderr.strip().splitlines()[-1]
    assert line.startswith("shellrt: ")
    return line[len("shellrt: "):]


def test_missing_file_is_an_input_error(tmp_path):
    with pytest.raises(OSError):
        shellrt.Scene.load(str(tmp_path / "none.shell"))
    require_volume_files()
    with pytest.raises(shellrt.InputError) as e:
        shellrt.read_volume(str(tmp_path / "none.mha"))
    assert isinstance(e.value, OSError) and "no such file" in str(e.value)


def test_corrupt_files_are_input_errors(tmp_path, phantom):
    shellrt.Scene(phantom).save(str(tmp_path / "s.shell"))
    data = bytearray((tmp_path / "s.shell").read_bytes())
    data[len(data) // 2] ^= 0xFF
    (tmp_path / "s.shell").write_bytes(bytes(data))
    with pytest.raises(shellrt.InputError):
        shellrt.Scene.load(str(tmp_path / "s.shell"))
    require_volume_files()
    (tmp_path / "bad.mha").write_text("ObjectType = Image\nNDims = 3\nDimSize = 4 4\n")
    with pytest.raises(shellrt.InputError):
        shellrt.read_volume(str(tmp_path / "bad.mha"))


@pytest.mark.skipif(READS_FILES, reason="built with ITK: read_volume reads files")
def test_a_build_without_itk_refuses_volume_files_in_one_line(tmp_path, phantom):
    with pytest.raises(RuntimeError, match="built without ITK") as e:
        shellrt.read_volume(str(tmp_path / "ct.mha"))
    assert "\n" not in str(e.value) and "shellrt.Volume(array, spacing, origin)" in str(e.value)
    # Volumes from arrays are whole volumes still.
    volume = shellrt.Volume(phantom.array.astype(np.int16), phantom.spacing, phantom.origin)
    assert volume.format == "array" and volume.voxel_type == "int16" and volume.holds_hu


@pytest.mark.parametrize("python, flags", [
    (dict(sid=300), {"--sid": "300"}),
    (dict(sad=-1), {"--sad": "-1"}),
    (dict(size=0), {"-z": "0 0"}),
    (dict(tolerance=1.5), {"--tolerance": "1.5"}),
    (dict(sad=10), {"--sad": "10"}),
    (dict(isocenter=(5000, 0, 0)), {"-o": "5000 0 0"}),
])
def test_geometry_errors_match_the_cli(cli, tmp_path, phantom_file, python, flags):
    options = {"-r": "16 16", "--sad": "400", "--sid": "700", "-z": "300 300", **flags}
    expected = cli_message(cli, "drr", phantom_file, "-O", tmp_path / "x-", "-t", "raw",
                           *[item for pair in options.items() for item in pair])
    with pytest.raises(ValueError) as e:
        shellrt.drr(shellrt.read_volume(phantom_file), **{**KW, **python})
    assert str(e.value) == expected


@pytest.mark.parametrize("keyword, flag, value, message", [
    ("hu_conversion", "--hu-conversion", "log", "unknown HU conversion log (auto, none or linear)"),
    ("structure", "--structure", "octree", "unknown structure octree (auto, shell, kdrope or dda)"),
    ("backend", "--backend", "cuda", "unknown backend cuda (scalar, simd or opencl)"),
])
def test_unknown_choices_are_named_as_the_cli_names_them(cli, tmp_path, phantom_file, keyword,
                                                         flag, value, message):
    # The CLI refuses them while parsing its command line (exit status 2), in the same words.
    p = cli("drr", phantom_file, "-O", tmp_path / "x-", flag, value, check=False)
    assert p.returncode == 2 and f"{flag}: {message}" in p.stderr
    with pytest.raises(ValueError) as e:
        shellrt.drr(shellrt.read_volume(phantom_file), **{**KW, keyword: value})
    assert str(e.value) == message


def test_scene_refuses_a_tolerance(phantom):
    with pytest.raises(ValueError, match="saved scene holds no CT"):
        shellrt.drr(shellrt.Scene(phantom), tolerance=0.01, **KW)


def test_bad_arguments_raise_value_error(phantom):
    with pytest.raises(ValueError, match="unknown structure"):
        shellrt.drr(phantom, structure="octree", **KW)
    with pytest.raises(ValueError, match="unknown backend cuda"):
        shellrt.drr(phantom, backend="cuda", **KW)
    with pytest.raises(ValueError, match="unknown layout"):
        shellrt.Scene(phantom, layout="dense")
    with pytest.raises(ValueError, match="unknown partitioner"):
        shellrt.Scene(phantom, partitioner="grid")
    with pytest.raises(ValueError, match="not finite"):
        shellrt.Volume(np.full((2, 2, 2), np.nan))
    with pytest.raises(ValueError, match="spacing"):
        shellrt.Volume(np.zeros((2, 2, 2)), spacing=(1.0, 0.0, 1.0))
    with pytest.raises(ValueError, match="integers or floats"):
        shellrt.Volume(np.zeros((2, 2, 2), dtype=np.complex64))
    with pytest.raises(TypeError):
        shellrt.drr(np.zeros((2, 2, 2)), **KW)


@pytest.mark.parametrize("shape", [(4, 5), (4,), (2, 3, 4, 5)])
def test_a_volume_not_3d_is_one_line_of_ours(shape):
    with pytest.raises(ValueError) as refused:
        shellrt.Volume(np.zeros(shape, dtype=np.float32))
    message = str(refused.value)
    assert message.startswith("the volume array must be 3-D, indexed [z, y, x]; got ")
    assert f"shape {shape}" in message and "\n" not in message


def test_bad_rays_raise_value_error(phantom):
    with pytest.raises(ValueError, match=r"\(N, 6\)"):
        shellrt.trace(phantom, np.zeros((3, 7), dtype=np.float32))
    with pytest.raises(ValueError, match="ray 0 is invalid"):
        shellrt.trace(phantom, np.zeros((1, 6), dtype=np.float32))
    with pytest.raises(ValueError, match="unknown query"):
        shellrt.trace(phantom, np.ones((1, 6)), query="hits")


def test_existing_scene_file_needs_overwrite(tmp_path, phantom):
    scene = shellrt.Scene(phantom)
    scene.save(str(tmp_path / "s.shell"))
    with pytest.raises(shellrt.OutputError, match="exists") as e:
        scene.save(str(tmp_path / "s.shell"))
    assert isinstance(e.value, OSError)
    scene.save(str(tmp_path / "s.shell"), overwrite=True)
