"""shellrt.batch on a LocalCluster of worker processes: the images of a single-process
shellrt.drr bit for bit, a worker killed mid-run, a corrupt CT, re-runs, the command line."""

import json
import os
import subprocess
import sys
import time

import numpy as np
import pytest

import shellrt
import shellrt.batch as batch
from shellrt._batch_folder import PARTIAL
from conftest import require_volume_files, write_mha

distributed = pytest.importorskip("distributed")

GEOMETRY = dict(sad=400.0, sid=700.0, resolution=(40, 32), size=(300.0, 240.0), angles=5,
                start_angle=10.0, angle_step=360.0 / 7)


@pytest.fixture(scope="module")
def client():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address="127.0.0.1:0") as cluster, \
            distributed.Client(cluster) as c:
        yield c


@pytest.fixture(scope="module")
def cts(tmp_path_factory):
    """Two small CTs of different grids (the phantom in HU at two samplings) and a corrupt
    one: a MetaImage cut short in its voxels."""
    require_volume_files()
    folder = tmp_path_factory.mktemp("cts")
    paths = []
    for name, shape, spacing in (("thorax", (24, 40, 40), (4.0, 4.0, 5.0)),
                                 ("coarse", (16, 28, 32), (5.0, 6.0, 7.0))):
        v = shellrt.phantom(shape=shape, spacing=spacing)
        paths.append(write_mha(folder / f"{name}.mha", v.array.astype(np.int16), v.spacing,
                               v.origin))
    corrupt = folder / "corrupt.mha"
    corrupt.write_bytes(open(paths[0], "rb").read()[:-1000])
    return paths, str(corrupt)


def same_bits(a, b):
    return a.shape == b.shape and np.array_equal(a.view(np.uint32), b.view(np.uint32))


def manifest(out):
    return json.loads((out / batch.MANIFEST).read_text())


def outputs(out, ct_name, count):
    return [np.load(out / ct_name / f"view-{k:04d}.npy") for k in range(count)]


def test_views_equal_a_single_process_run_bit_for_bit(client, cts, tmp_path):
    good, _ = cts
    out = tmp_path / "out"
    summary = batch.run(good, GEOMETRY, out, client=client, structure="dda")
    assert (summary.done, summary.failed, summary.total) == (10, 0, 10) and summary.ok
    for path, name in zip(good, ("thorax", "coarse")):
        expected = shellrt.drr(shellrt.read_volume(path), **GEOMETRY, structure="dda")
        for k, image in enumerate(outputs(out, name, GEOMETRY["angles"])):
            assert same_bits(image, expected.images[k])
    entries = manifest(out)["views"]
    assert len(entries) == 10
    for e in entries:
        assert e["status"] == "done" and e["error"] is None and e["plan"]["structure"] == "dda"
        assert (out / e["output"]).stat().st_size == e["bytes"]
    # Each worker read each CT at most once, however many of its views it traced.
    loads = client.run(lambda: batch._cache.loads)
    assert sum(loads.values()) <= len(loads) * len(good)
    assert not [p for p in out.rglob("*") if p.name.endswith(PARTIAL)]


def test_planned_views_and_scenes_equal_shellrt_drr(client, cts, tmp_path):
    good, _ = cts
    views = [dict(GEOMETRY, angles=2), dict(sad=500.0, sid=800.0, resolution=24, size=280.0,
                                            normal=(1.0, 0.0, 0.0), angles=1)]
    per_view = batch.expand_views(views)
    assert len(per_view) == 3
    planned = batch.run(good[:1], views, tmp_path / "planned", client=client, tolerance=0.02,
                        structure="shell", views_per_task=2)
    assert planned.done == 3
    volume = shellrt.read_volume(good[0])
    entries = {e["view"]: e for e in manifest(tmp_path / "planned")["views"]}
    # A task's two views of one geometry are planned together, as one drr call plans them;
    # the third view, of another geometry, alone.
    together = shellrt.drr(volume, **views[0], tolerance=0.02, structure="shell")
    alone = shellrt.drr(volume, **views[1], tolerance=0.02, structure="shell")
    for k, (expected, image) in enumerate([(together, 0), (together, 1), (alone, 0)]):
        assert same_bits(np.load(tmp_path / "planned" / "thorax" / f"view-{k:04d}.npy"),
                         expected.images[image])
        plan = entries[k]["plan"]
        assert plan["views_planned_together"] == (2 if expected is together else 1)
        assert plan["measured"] and 0.0 < plan["error_worst"] <= 0.02
        assert plan["error_worst"] == expected.error_worst

    options = dict(partitioner="octree", max_deviation=40.0, layout="compressed")
    scenes = batch.run(good, GEOMETRY, tmp_path / "scenes", client=client, scene=options)
    assert scenes.done == 10
    for path, name in zip(good, ("thorax", "coarse")):
        expected = shellrt.drr(shellrt.Scene(shellrt.read_volume(path), **options), **GEOMETRY)
        for k, image in enumerate(outputs(tmp_path / "scenes", name, GEOMETRY["angles"])):
            assert same_bits(image, expected.images[k])


def test_a_corrupt_ct_fails_only_its_own_views(client, cts, tmp_path):
    good, corrupt = cts
    with pytest.raises(shellrt.InputError) as refused:
        shellrt.read_volume(corrupt)
    out = tmp_path / "out"
    summary = batch.run([good[0], corrupt, good[1]], GEOMETRY, out, client=client)
    assert (summary.done, summary.failed) == (10, 5) and not summary.ok
    assert summary.errors == {str(refused.value): 5}
    assert "\n" not in str(refused.value)
    for e in manifest(out)["views"]:
        if e["ct"] == corrupt:
            assert e["status"] == "failed" and e["error"] == str(refused.value)
            assert not (out / e["output"]).exists()
        else:
            assert e["status"] == "done"
    assert any(line.startswith("failed (5 views): ") for line in summary.lines())


def test_a_refused_view_fails_alone_in_its_task(client, cts, tmp_path):
    good, _ = cts
    # sad 100 mm: the source lies inside the phantom (80 mm from its centre along x and y) at
    # 45 degrees, outside at 0 and 90; the three views go to one task, as one run.
    views = dict(sad=100.0, sid=300.0, resolution=8, size=100.0, angles=3, angle_step=45.0)
    with pytest.raises(ValueError) as refused:
        shellrt.drr(shellrt.read_volume(good[0]), **dict(views, angles=1, start_angle=45.0))
    summary = batch.run(good[:1], views, tmp_path / "out", client=client, views_per_task=3)
    assert (summary.done, summary.failed) == (2, 1)
    assert summary.errors == {str(refused.value): 1}
    status = {e["view"]: e["status"] for e in manifest(tmp_path / "out")["views"]}
    assert status == {0: "done", 1: "failed", 2: "done"}


def test_rerun_skips_done_views_and_retraces_the_rest(client, cts, tmp_path):
    good, corrupt = cts
    out = tmp_path / "out"
    first = batch.run([good[0], corrupt], GEOMETRY, out, client=client, format="raw")
    assert (first.done, first.failed) == (5, 5)
    kept = out / "thorax" / "view-0001.raw"
    before = kept.stat().st_mtime_ns
    (out / "thorax" / "view-0003.raw").unlink()
    with open(out / "thorax" / "view-0004.raw", "r+b") as f:
        f.truncate(100)
    second = batch.run([good[0], corrupt], GEOMETRY, out, client=client, format="raw")
    # The two damaged outputs and the corrupt CT's views again; the other three skipped.
    assert (second.done, second.skipped, second.failed) == (2, 3, 5)
    assert kept.stat().st_mtime_ns == before
    expected = shellrt.drr(shellrt.read_volume(good[0]), **GEOMETRY)
    w, h = GEOMETRY["resolution"]
    for k in range(5):
        image = np.fromfile(out / "thorax" / f"view-{k:04d}.raw", dtype="<f4").reshape(h, w)
        assert same_bits(image, expected.images[k])
    # By the scheduler's address, as a run on a real cluster connects.
    third = batch.run([good[0]], GEOMETRY, out, scheduler=client.scheduler.address, format="raw")
    assert (third.done, third.skipped, third.failed) == (0, 5, 0)

    # Other parameters over done views are refused, unless asked; so are files not its own.
    with pytest.raises(shellrt.OutputError, match="other parameters"):
        batch.run([good[0]], GEOMETRY, out, client=client, format="raw", tolerance=0.02)
    redone = batch.run([good[0]], dict(GEOMETRY, angles=1), out, client=client, format="raw",
                       hu_conversion="none", overwrite=True)
    assert redone.done == 1
    (out / "notes.txt").write_text("mine")
    with pytest.raises(shellrt.OutputError, match="notes.txt: not written by shellrt.batch"):
        batch.run([good[0]], GEOMETRY, out, client=client, format="raw")
    assert (out / "notes.txt").read_text() == "mine"


def test_a_worker_killed_mid_run_loses_nothing(client, cts, tmp_path):
    good, _ = cts
    geometry = dict(GEOMETRY, resolution=(96, 80), angles=12)
    killed = []

    async def die():
        os._exit(1)

    def kill_a_busy_worker(entry):
        if killed:
            return
        busy = [w for w, keys in client.processing().items() if keys]
        if busy:
            killed.append(busy[0])
            # Not waited for: the worker dies, as a killed one does, without answering.
            client.run(die, workers=busy[:1], wait=False)

    summary = batch.run(good, geometry, tmp_path / "out", client=client, structure="dda",
                        views_per_task=2, progress=kill_a_busy_worker)
    assert killed, "no worker was busy to kill"
    assert (summary.done, summary.failed) == (24, 0), summary.errors
    for path, name in zip(good, ("thorax", "coarse")):
        expected = shellrt.drr(shellrt.read_volume(path), **geometry, structure="dda")
        for k, image in enumerate(outputs(tmp_path / "out", name, geometry["angles"])):
            assert same_bits(image, expected.images[k])
    assert not [p for p in (tmp_path / "out").rglob("*") if p.name.endswith(PARTIAL)]
    # The nanny restarts the killed worker; later tests get two workers again.
    client.wait_for_workers(2, timeout=30)
    deadline = time.monotonic() + 30
    while killed[0] in client.scheduler_info()["workers"] and time.monotonic() < deadline:
        time.sleep(0.1)
    assert killed[0] not in client.scheduler_info()["workers"]


def test_the_worker_cache_keeps_the_latest_used_within_its_budget():
    cache = batch._Cache()

    def sized(n):
        return lambda: (object(), n)

    first = cache.get("a", sized(40), budget=100)
    cache.get("b", sized(40), budget=100)
    assert cache.get("a", sized(40), budget=100) is first and cache.loads == 2
    cache.get("c", sized(40), budget=100)  # over the budget: b, the least recently used, goes
    assert cache.keys() == ["a", "c"]
    cache.get("huge", sized(101), budget=100)  # larger than the budget: used, not kept
    assert cache.keys() == ["a", "c"] and cache.loads == 4


def test_the_command_line(client, cts, tmp_path):
    good, corrupt = cts

    def cli(*args):
        return subprocess.run([sys.executable, "-m", "shellrt.batch", *map(str, args)],
                              capture_output=True, text=True, timeout=120)

    listing = tmp_path / "cts.txt"
    listing.write_text(f"# the batch\n{good[0]}\n\n{corrupt}\n")
    flags = ["--sad", "400", "--sid", "700", "-r", "40 32", "-z", "300 240", "-a", "3",
             "--start-angle", "10"]
    p = cli("--list", listing, good[1], "-O", tmp_path / "out", "--local-workers", "2", *flags)
    assert p.returncode == 1, p.stderr
    assert p.stdout.startswith("6 done, 0 skipped (done before), 3 failed, of 9 views")
    assert f"failed (3 views): {corrupt}" in p.stdout
    expected = shellrt.drr(shellrt.read_volume(good[1]), sad=400, sid=700, resolution=(40, 32),
                           size=(300, 240), angles=3, start_angle=10)
    for k, image in enumerate(outputs(tmp_path / "out", "coarse", 3)):
        assert same_bits(image, expected.images[k])

    p = cli(good[0], "-O", tmp_path / "out", "--json", *flags)
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["skipped"] == 3

    # The console script pip installs, on a running scheduler.
    script = os.path.join(os.path.dirname(sys.executable), "shellrt-batch")
    p = subprocess.run([script, good[0], "-O", tmp_path / "scheduled", "--scheduler",
                        client.scheduler.address, "--json", *flags],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["done"] == 3
    expected = shellrt.drr(shellrt.read_volume(good[0]), sad=400, sid=700, resolution=(40, 32),
                           size=(300, 240), angles=3, start_angle=10)
    for k, image in enumerate(outputs(tmp_path / "scheduled", "thorax", 3)):
        assert same_bits(image, expected.images[k])

    for args, message in (
            (["-O", tmp_path / "o2"], "shellrt-batch: no CTs: give their paths or --list FILE"),
            ([good[0], "-O", tmp_path / "o3", "-r", "4 x"], "shellrt-batch: -r takes 1 or 2 "),
            ([good[0], "-O", listing], f"shellrt-batch: {listing}: exists and is not a folder")):
        p = cli(*args)
        assert p.returncode == 1 and p.stderr.startswith(message) and p.stderr.count("\n") == 1
