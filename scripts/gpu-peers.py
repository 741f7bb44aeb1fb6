#!/usr/bin/env python3
"""Times third-party GPU DRR projectors ("peers") on the views of shell's GPU benchmark.

usage: scripts/gpu-peers.py DIR [--csv PATH] [--repeats N] [--warmup N] [--peers astra,nanodrr]
                                [--nanodrr-samples N ...]
       scripts/gpu-peers.py --self-check [--csv PATH]

DIR holds views.json, written by the C++ benchmark (all lengths in mm):

    {"dims": [nx, ny, nz], "spacing": [sx, sy, sz], "origin": [ox, oy, oz], "mu": "mu.raw",
     "views": [{"source": [x, y, z], "center": [x, y, z], "u": [x, y, z], "v": [x, y, z],
                "resolution": [W, H], "center_px": [c0, r0], "exact": "exact-0.raw",
                "ours_kernel_s": float, "ours_total_s": float}, ...]}

mu.raw is float32 attenuation per mm, x fastest (numpy shape (nz, ny, nx)); voxel (i, j, k) has
its centre at origin + (i sx, j sy, k sz) and the volume's box is the voxel centres +- half a
voxel. Pixel (c, r) lies at center + (c - c0) u + (r - r0) v, its ray goes from source to it,
and exact-N.raw (float32, (H, W)) is the exact line integral of mu along it through the box.

Peers:
  astra    ASTRA Toolbox, cone_vec geometry, the 'cuda3d' projector (FP3D_CUDA). Volume
           geometry is the box itself; ASTRA >= 2.0 takes non-cubic voxels in 3D.
  nanodrr  nanodrr's fused Triton ray marcher (backend="triton"), at its default samples per
           ray and at 500, plus any --nanodrr-samples.

Each peer is timed with all views in one call ("batched", when the views share a resolution)
and with one view per call, per view, as the median of --repeats runs after --warmup runs:
"kernel" with volume and image resident on the GPU (ASTRA: arrays linked through DLPack;
nanodrr: CUDA events), "kernel+transfer" with the volume uploaded from host memory and the image
downloaded inside the timed region. "ours" is the exact DDA's time from views.json.

Errors are over body pixels (exact >= 0.1 x that view's maximum): max and mean of
|peer - exact| / exact, the median of peer / exact, and the same errors after dividing the
peer by that median ratio (a normalisation difference shows as a ratio far from 1 with small
rescaled errors; a geometry mistake as large errors either way, which prints a warning).

The Markdown table goes to stdout, one flushed row at a time; --csv writes the same rows.
A peer that fails to import or run prints "peer NAME: error" and the others go on.

--self-check writes a synthetic DIR to a temporary directory (two constant boxes of voxels,
anisotropic spacing, tilted and off-centre detectors, exact images from the analytic chords
through the boxes), runs every peer on it and exits non-zero unless each peer that ran agrees
with the chords. It runs without a GPU as far as the peers do (nanodrr's torch backend on CPU).
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import dataclasses
import functools
import importlib.metadata
import importlib.util
import inspect
import json
import statistics
import sys
import tempfile
import time
import types
from pathlib import Path

import numpy as np
import torch

BODY_FRACTION = 0.1  # body pixels: exact >= this fraction of the view's maximum
GEOMETRY_WARNING = 0.10  # mean relative error beyond which the geometry is suspect
ISSUE_SAMPLES = 500  # nanodrr's samples per ray as the issue states its default
SELF_CHECK_MEAN = 0.03  # self-check: largest mean relative error accepted
SELF_CHECK_RATIO = 0.01  # self-check: largest |median ratio - 1| accepted

COLUMNS = [
    "peer",
    "version",
    "settings",
    "views",
    "kernel ms/view",
    "kernel+transfer ms/view",
    "ours kernel ms/view",
    "ours kernel+transfer ms/view",
    "kernel ratio peer/ours",
    "kernel+transfer ratio peer/ours",
    "err max",
    "err mean",
    "median ratio",
    "err max (÷ median ratio)",
    "err mean (÷ median ratio)",
]


@dataclasses.dataclass
class View:
    source: np.ndarray
    center: np.ndarray
    u: np.ndarray
    v: np.ndarray
    width: int
    height: int
    c0: float
    r0: float
    exact: np.ndarray
    ours_kernel_s: float | None
    ours_total_s: float | None


@dataclasses.dataclass
class Bench:
    mu: np.ndarray  # (nz, ny, nx) float32
    spacing: np.ndarray
    origin: np.ndarray
    views: list[View]

    def box(self):
        """World bounds (lo, hi) of the volume: voxel centres +- half a voxel."""
        extent = np.array(self.mu.shape[::-1], dtype=np.float64)
        lo = self.origin - 0.5 * self.spacing
        return lo, lo + extent * self.spacing


def vec(values):
    return np.asarray(values, dtype=np.float64)


def load_bench(directory):
    directory = Path(directory)
    meta = json.loads((directory / "views.json").read_text())
    nx, ny, nz = meta["dims"]
    mu = np.fromfile(directory / meta["mu"], dtype="<f4").reshape(nz, ny, nx)
    views = []
    for entry in meta["views"]:
        width, height = entry["resolution"]
        exact = np.fromfile(directory / entry["exact"], dtype="<f4").reshape(height, width)
        views.append(
            View(
                source=vec(entry["source"]),
                center=vec(entry["center"]),
                u=vec(entry["u"]),
                v=vec(entry["v"]),
                width=width,
                height=height,
                c0=float(entry["center_px"][0]),
                r0=float(entry["center_px"][1]),
                exact=exact,
                ours_kernel_s=entry.get("ours_kernel_s"),
                ours_total_s=entry.get("ours_total_s"),
            )
        )
    return Bench(mu, vec(meta["spacing"]), vec(meta["origin"]), views)


def pixel_points(view):
    """World positions (H, W, 3) of the view's pixels."""
    cols = np.arange(view.width) - view.c0
    rows = np.arange(view.height) - view.r0
    return view.center + rows[:, None, None] * view.v + cols[None, :, None] * view.u


# ----------------------------------------------------------------------------- errors


@dataclasses.dataclass
class Errors:
    max: float
    mean: float
    median_ratio: float
    scaled_max: float
    scaled_mean: float


def errors(images, views):
    """Relative errors of the peer's images against exact over body pixels, all views pooled."""
    ratios = []
    for image, view in zip(images, views):
        if image.shape != view.exact.shape:
            raise ValueError(f"image shape {image.shape} != exact shape {view.exact.shape}")
        exact = view.exact.astype(np.float64)
        body = exact >= BODY_FRACTION * exact.max()
        ratios.append(image.astype(np.float64)[body] / exact[body])
    ratio = np.concatenate(ratios)
    median = float(np.median(ratio))
    error = np.abs(ratio - 1.0)
    scaled = np.abs(ratio / median - 1.0)
    return Errors(error.max(), error.mean(), median, scaled.max(), scaled.mean())


# ----------------------------------------------------------------------------- timing


def sync():
    if torch.cuda.is_available():
        torch.cuda.synchronize()


def wall_seconds(fn, repeats, warmup):
    """Median wall-clock seconds of fn() between device synchronisations."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        sync()
        start = time.perf_counter()
        fn()
        sync()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def event_seconds(fn, repeats, warmup):
    """Median seconds of fn() between CUDA events on the current stream (wall clock on CPU)."""
    if not torch.cuda.is_available():
        return wall_seconds(fn, repeats, warmup)
    for _ in range(warmup):
        fn()
    torch.cuda.synchronize()
    times = []
    for _ in range(repeats):
        start = torch.cuda.Event(enable_timing=True)
        end = torch.cuda.Event(enable_timing=True)
        start.record()
        fn()
        end.record()
        end.synchronize()
        times.append(start.elapsed_time(end) / 1e3)
    return statistics.median(times)


# ----------------------------------------------------------------------------- peers


def install_import_stubs():
    """Stand in for two large packages that the peers import but this script never uses.

    nanodrr.data.subject imports torchio (ScalarImage, LabelMap) for loading files only;
    astra imports scipy.sparse and scipy.sparse.linalg for its sparse-matrix and OpTomo helpers.
    A stub is installed only where the real package is missing.
    """
    stubs = {
        "torchio": ("ScalarImage", "LabelMap"),
        "scipy": (),
        "scipy.sparse": ("csr_matrix",),
        "scipy.sparse.linalg": ("LinearOperator",),
    }
    for name, classes in stubs.items():
        top = sys.modules.get(name.split(".")[0])
        if top is None:
            installed = importlib.util.find_spec(name.split(".")[0]) is not None
        else:
            installed = not hasattr(top, "_gpu_peers_stub")
        if installed or name in sys.modules:
            continue
        module = types.ModuleType(name)
        module._gpu_peers_stub = True
        for cls in classes:
            module.__dict__[cls] = type(cls, (), {"__init__": _stub_init(f"{name}.{cls}")})
        sys.modules[name] = module
        parent, _, child = name.rpartition(".")
        if parent:
            setattr(sys.modules[parent], child, module)


def _stub_init(qualname):
    def __init__(self, *args, **kwargs):
        raise ImportError(f"{qualname} is a stub installed by gpu-peers.py: not installed")

    return __init__


def version_of(distribution):
    try:
        return importlib.metadata.version(distribution)
    except importlib.metadata.PackageNotFoundError:
        return "?"


@dataclasses.dataclass
class Measurement:
    settings: str
    views: list[View]
    images: list[np.ndarray]
    kernel_s: float | None  # per view
    total_s: float  # per view


def view_groups(bench):
    """(label, list of view lists): all views in one call when they share a resolution, and
    one view per call."""
    groups = []
    if len({(v.width, v.height) for v in bench.views}) == 1 and len(bench.views) > 1:
        groups.append(("batched", [bench.views]))
    groups.append(("one view per call", [[view] for view in bench.views]))
    return groups


def measure(settings, calls, repeats, warmup, kernel_timer):
    """Times each call of a grouping; `calls` yields (views, kernel, host) per call, where
    kernel() runs with everything resident on the GPU (or is None) and host() does the whole
    upload-project-download and returns the images."""
    images, views, kernel_s, total_s = [], [], [], []
    for call_views, kernel, host in calls:
        n = len(call_views)
        if kernel is not None:
            kernel_s.append(kernel_timer(kernel, repeats, warmup) / n)
        total_s.append(wall_seconds(host, repeats, warmup) / n)
        images.extend(host())
        views.extend(call_views)
    kernel = statistics.fmean(kernel_s) if kernel_s else None
    return Measurement(settings, views, images, kernel, statistics.fmean(total_s))


class Astra:
    name = "astra"

    def __init__(self, bench):
        install_import_stubs()
        import astra

        if not astra.use_cuda():
            raise RuntimeError("ASTRA finds no CUDA device")
        self.astra = astra
        self.bench = bench
        self.version = version_of("astra-toolbox")
        self.notes = []

    def vol_geom(self):
        (x0, y0, z0), (x1, y1, z1) = self.bench.box()
        nz, ny, nx = self.bench.mu.shape
        return self.astra.create_vol_geom(ny, nx, nz, x0, x1, y0, y1, z0, z1)

    @staticmethod
    def vectors(view):
        """ASTRA's cone_vec row: source, detector centre (the middle of the pixel array), the
        step from pixel (0, 0) to (0, 1) (next column) and from (0, 0) to (1, 0) (next row)."""
        middle = (
            view.center
            + ((view.width - 1) / 2 - view.c0) * view.u
            + ((view.height - 1) / 2 - view.r0) * view.v
        )
        return np.concatenate([view.source, middle, view.u, view.v])

    def proj_geom(self, views):
        vectors = np.stack([self.vectors(view) for view in views])
        return self.astra.create_proj_geom("cone_vec", views[0].height, views[0].width, vectors)

    def forward(self, vol_id, sino_id, projector_id):
        cfg = self.astra.astra_dict("FP3D_CUDA")
        cfg["ProjectorId"] = projector_id
        cfg["VolumeDataId"] = vol_id
        cfg["ProjectionDataId"] = sino_id
        return self.astra.algorithm.create(cfg)

    def host_run(self, vol_geom, proj_geom, projector_id, n):
        """The ordinary host-array call: volume in, images out."""
        astra = self.astra
        vol_id = astra.data3d.create("-vol", vol_geom, self.bench.mu)
        sino_id = astra.data3d.create("-sino", proj_geom, 0)
        algorithm_id = self.forward(vol_id, sino_id, projector_id)
        astra.algorithm.run(algorithm_id)
        sino = astra.data3d.get(sino_id)
        astra.algorithm.delete(algorithm_id)
        astra.data3d.delete([vol_id, sino_id])
        return [sino[:, i, :] for i in range(n)]

    def calls(self, groups):
        """Per call: the linked-GPU-array run (FP3D_CUDA still copies the volume into a CUDA
        array each run, as it does for host arrays) and the host-array run."""
        astra = self.astra
        vol_geom = self.vol_geom()
        vol = torch.from_numpy(self.bench.mu).cuda()
        for views in groups:
            proj_geom = self.proj_geom(views)
            projector_id = astra.create_projector("cuda3d", proj_geom, vol_geom)
            data_ids, algorithm_ids, kernel = [], [], None
            if vol is not None:
                try:
                    sino = torch.zeros(views[0].height, len(views), views[0].width, device="cuda")
                    data_ids.append(astra.data3d.link("-vol", vol_geom, vol))
                    data_ids.append(astra.data3d.link("-sino", proj_geom, sino))
                    algorithm_ids.append(self.forward(*data_ids, projector_id))
                    kernel = functools.partial(astra.algorithm.run, algorithm_ids[0])
                except Exception as error:  # noqa: BLE001  # no GPU link in this build
                    self.notes.append(f"GPU link failed ({error}): kernel time not measured")
                    vol = None
            host = functools.partial(self.host_run, vol_geom, proj_geom, projector_id, len(views))
            try:
                yield views, kernel, host
            finally:
                for algorithm_id in algorithm_ids:
                    astra.algorithm.delete(algorithm_id)
                for data_id in data_ids:
                    astra.data3d.delete(data_id)
                astra.projector3d.delete(projector_id)

    def run(self, args):
        for label, groups in view_groups(self.bench):
            settings = f"cone_vec, cuda3d FP3D_CUDA, {label}"
            yield measure(settings, self.calls(groups), args.repeats, args.warmup, wall_seconds)


class Nanodrr:
    name = "nanodrr"

    def __init__(self, bench):
        install_import_stubs()
        from nanodrr.data import Subject
        from nanodrr.drr import DRR, render

        self.DRR = DRR
        self.bench = bench
        self.version = version_of("nanodrr")
        self.notes = []
        self.default_samples = inspect.signature(render).parameters["n_samples"].default
        self.device = torch.device("cuda" if torch.cuda.is_available() else "cpu")
        self.backend = "triton" if self.device.type == "cuda" else "torch"

        voxel_to_world = np.diag([*bench.spacing, 1.0])
        voxel_to_world[:3, 3] = bench.origin
        lo, hi = bench.box()
        image = torch.from_numpy(bench.mu).to(self.device)[None, None]
        self.subject = Subject(
            image,
            torch.zeros(1, 1, 1, 1, 1, device=self.device),  # labels are read only if max_label > 0
            self.tensor(voxel_to_world),
            self.tensor(np.linalg.inv(voxel_to_world)),
            Subject._make_voxel_to_grid(image.shape).to(self.device),
            self.tensor((lo + hi) / 2),
            max_label=0,
            convert_to_mu=False,
        )

    def tensor(self, array):
        return torch.as_tensor(np.asarray(array), dtype=torch.float32, device=self.device)

    @staticmethod
    def camera(view):
        """nanodrr's (k_inv, sdd, rt_inv) for the view: camera at the source, z along the
        detector normal, x along u, detector plane z = sdd; a pixel's camera position is
        sdd * k_inv @ (c + 0.5, r + 0.5, 1) and rt_inv (rigid) takes it to world."""
        normal = np.cross(view.u, view.v)
        normal /= np.linalg.norm(normal)
        to_center = view.center - view.source
        if normal @ to_center < 0:
            normal = -normal
        e1 = view.u / np.linalg.norm(view.u)
        rotation = np.stack([e1, np.cross(normal, e1), normal], axis=1)
        sdd = normal @ to_center
        u, v, c = rotation.T @ view.u, rotation.T @ view.v, rotation.T @ to_center
        k_inv = np.stack([u, v, c - (view.c0 + 0.5) * u - (view.r0 + 0.5) * v], axis=1) / sdd
        rt_inv = np.eye(4)
        rt_inv[:3, :3] = rotation
        rt_inv[:3, 3] = view.source
        return k_inv, sdd, rt_inv

    def calls(self, groups, n_samples):
        host_mu = torch.from_numpy(self.bench.mu)
        for views in groups:
            k_inv, sdd, rt_inv = zip(*(self.camera(view) for view in views))
            drr = self.DRR(
                self.tensor(np.stack(k_inv)), self.tensor(sdd), views[0].height, views[0].width
            )
            rt_inv = self.tensor(np.stack(rt_inv))

            def kernel(drr=drr, rt_inv=rt_inv):
                return drr(self.subject, rt_inv, n_samples=n_samples, backend=self.backend)

            def host(kernel=kernel):
                self.subject._image_hu = host_mu.to(self.device)[None, None]
                return list(kernel()[:, 0].cpu().numpy())

            yield views, kernel, host

    def run(self, args):
        samples = dict.fromkeys([self.default_samples, ISSUE_SAMPLES, *args.nanodrr_samples])
        for n_samples in samples:
            default = " (default)" if n_samples == self.default_samples else ""
            for label, groups in view_groups(self.bench):
                settings = f"{self.backend}, n_samples={n_samples}{default}, {label}"
                calls = self.calls(groups, n_samples)
                yield measure(settings, calls, args.repeats, args.warmup, event_seconds)


PEERS = {"astra": Astra, "nanodrr": Nanodrr}


# ----------------------------------------------------------------------------- report


class Report:
    """The Markdown table on stdout and the CSV, one flushed row at a time; a note between
    rows is followed by the header again so that each table stays well-formed."""

    def __init__(self, csv_file):
        self.header_due = True
        self.csv_file = csv_file
        self.csv = csv.writer(csv_file) if csv_file else None
        if self.csv:
            self.csv.writerow(COLUMNS)
            self.csv_file.flush()

    def note(self, line):
        print(line, flush=True)
        self.header_due = True

    def row(self, cells):
        if self.header_due:
            print(flush=True)
            print("| " + " | ".join(COLUMNS) + " |")
            print("|" + "---|" * len(COLUMNS), flush=True)
            self.header_due = False
        print("| " + " | ".join(cells) + " |", flush=True)
        if self.csv:
            self.csv.writerow(cells)
            self.csv_file.flush()


def ms(seconds):
    return "n/a" if seconds is None else f"{seconds * 1e3:.3f}"


def ratio(peer_s, ours_s):
    return "n/a" if peer_s is None or not ours_s else f"{peer_s / ours_s:.2f}"


def mean_or_none(values):
    values = [value for value in values if value is not None]
    return sum(values) / len(values) if values else None


def report_measurement(report, peer, m):
    """Writes the row of one measurement; returns its errors."""
    e = errors(m.images, m.views)
    ours_kernel = mean_or_none(view.ours_kernel_s for view in m.views)
    ours_total = mean_or_none(view.ours_total_s for view in m.views)
    report.row(
        [
            peer.name,
            peer.version,
            m.settings,
            str(len(m.views)),
            ms(m.kernel_s),
            ms(m.total_s),
            ms(ours_kernel),
            ms(ours_total),
            ratio(m.kernel_s, ours_kernel),
            ratio(m.total_s, ours_total),
            f"{e.max:.2e}",
            f"{e.mean:.2e}",
            f"{e.median_ratio:.4f}",
            f"{e.scaled_max:.2e}",
            f"{e.scaled_mean:.2e}",
        ]
    )
    if min(e.mean, e.scaled_mean) > GEOMETRY_WARNING:
        report.note(
            f"WARNING: {peer.name} ({m.settings}): mean relative error {e.mean:.1%} "
            f"({e.scaled_mean:.1%} after ÷ median ratio) > {GEOMETRY_WARNING:.0%}: "
            "the geometry conversion is probably wrong (flipped or swapped axis?)"
        )
    return e


def run_peers(bench, args, report):
    """Runs the chosen peers; returns {peer name: [Errors, ...]} of those that produced rows."""
    results = {}
    for name in args.peers:
        try:
            peer = PEERS[name](bench)
            for m in peer.run(args):
                results.setdefault(name, []).append(report_measurement(report, peer, m))
            for line in peer.notes:
                report.note(f"peer {name}: {line}")
        except Exception as error:  # noqa: BLE001  # one peer's failure must not stop the others
            report.note(f"peer {name}: {type(error).__name__}: {error}")
        finally:
            sync()
    return results


# ----------------------------------------------------------------------------- self-check


def chords(source, points, lo, hi):
    """Length of each segment source -> point inside the box [lo, hi] (slab method)."""
    direction = points - source
    safe = np.where(direction == 0.0, 1e-300, direction)
    t_a, t_b = (lo - source) / safe, (hi - source) / safe
    t_in = np.clip(np.minimum(t_a, t_b).max(axis=-1), 0.0, 1.0)
    t_out = np.clip(np.maximum(t_a, t_b).min(axis=-1), 0.0, 1.0)
    return np.maximum(t_out - t_in, 0.0) * np.linalg.norm(direction, axis=-1)


def synthetic_bench():
    """Two constant boxes of whole voxels (the second small, dense and off-centre so that a
    flipped or swapped axis shows), anisotropic voxels, three views with tilted, off-centre,
    non-square-pixel detectors; exact images from the analytic chords."""
    dims = (40, 34, 26)  # nx, ny, nz
    spacing = vec([1.0, 1.25, 1.6])
    origin = vec([-18.0, -25.0, 7.0])
    mu = np.zeros(dims[::-1], dtype=np.float32)
    boxes = [((3, 2, 2), (37, 31, 24), 0.02), ((6, 20, 15), (16, 29, 22), 0.05)]
    for (i0, j0, k0), (i1, j1, k1), value in boxes:
        mu[k0:k1, j0:j1, i0:i1] += value
    bench = Bench(mu, spacing, origin, [])
    lo, hi = bench.box()
    middle = (lo + hi) / 2
    width, height = 56, 44
    directions = [vec([0.0, 1.0, 0.0]), vec([-1.0, 0.0, 0.0]), vec([0.6, 0.5, -0.62])]
    for index, direction in enumerate(directions):
        direction /= np.linalg.norm(direction)
        up = vec([0.1 * index, 0.0, 1.0])
        u = np.cross(direction, up)
        u /= np.linalg.norm(u)
        v = np.cross(u, direction)
        u, v = 1.9 * u, 2.3 * v
        source = middle - 300.0 * direction + vec([2.0, -3.0, 1.5])
        center = middle + 200.0 * direction + 3.0 * u - 2.0 * v
        view = View(source, center, u, v, width, height, 27.0 + index, 21.5, None, None, None)
        points = pixel_points(view)
        exact = np.zeros((height, width))
        for (i0, j0, k0), (i1, j1, k1), value in boxes:
            box_lo = origin + (vec([i0, j0, k0]) - 0.5) * spacing
            box_hi = origin + (vec([i1, j1, k1]) - 0.5) * spacing
            exact += value * chords(source, points, box_lo, box_hi)
        view.exact = exact.astype(np.float32)
        bench.views.append(view)
    return bench


def write_bench(bench, directory):
    directory = Path(directory)
    bench.mu.astype("<f4").tofile(directory / "mu.raw")
    views = []
    for index, view in enumerate(bench.views):
        name = f"exact-{index}.raw"
        view.exact.astype("<f4").tofile(directory / name)
        views.append(
            {
                "source": view.source.tolist(),
                "center": view.center.tolist(),
                "u": view.u.tolist(),
                "v": view.v.tolist(),
                "resolution": [view.width, view.height],
                "center_px": [view.c0, view.r0],
                "exact": name,
                "ours_kernel_s": view.ours_kernel_s,
                "ours_total_s": view.ours_total_s,
            }
        )
    meta = {
        "dims": list(bench.mu.shape[::-1]),
        "spacing": bench.spacing.tolist(),
        "origin": bench.origin.tolist(),
        "mu": "mu.raw",
        "views": views,
    }
    (directory / "views.json").write_text(json.dumps(meta, indent=1))


def self_check(args, report):
    with tempfile.TemporaryDirectory(prefix="gpu-peers-") as directory:
        write_bench(synthetic_bench(), directory)
        results = run_peers(load_bench(directory), args, report)
    failed = []
    for name, rows in results.items():
        for e in rows:
            if e.mean > SELF_CHECK_MEAN or abs(e.median_ratio - 1.0) > SELF_CHECK_RATIO:
                failed.append(name)
    passed = sorted(set(results) - set(failed))
    missing = sorted(set(args.peers) - set(results))
    print(
        f"\nself-check: passed {passed or 'none'}, failed {sorted(set(failed)) or 'none'}, "
        f"did not run {missing or 'none'} (limits: mean error {SELF_CHECK_MEAN:.0%}, "
        f"|median ratio - 1| {SELF_CHECK_RATIO:.0%})",
        flush=True,
    )
    return 1 if failed or not results else 0


# ----------------------------------------------------------------------------- main


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("dir", nargs="?", help="directory holding views.json")
    parser.add_argument("--csv", help="also write the rows as CSV to this path")
    parser.add_argument("--repeats", type=int, default=10, help="timed runs (median)")
    parser.add_argument("--warmup", type=int, default=2, help="untimed runs first")
    parser.add_argument(
        "--peers",
        type=lambda text: text.split(","),
        default=list(PEERS),
        help="comma-separated peers (default: all of %(default)s)",
    )
    parser.add_argument(
        "--nanodrr-samples",
        type=int,
        nargs="*",
        default=[],
        help="further samples per ray for nanodrr",
    )
    parser.add_argument("--self-check", action="store_true", help="check on synthetic data")
    args = parser.parse_args()
    if (args.dir is None) != args.self_check:
        parser.error("give DIR or --self-check")
    unknown = set(args.peers) - set(PEERS)
    if unknown:
        parser.error(f"unknown peers {sorted(unknown)}; known: {list(PEERS)}")
    sys.stdout.reconfigure(line_buffering=True)

    device = torch.cuda.get_device_name() if torch.cuda.is_available() else "none (CPU only)"
    print(f"device: {device}; torch {torch.__version__}", flush=True)
    with contextlib.ExitStack() as stack:
        csv_file = stack.enter_context(open(args.csv, "w", newline="")) if args.csv else None
        report = Report(csv_file)
        if args.self_check:
            return self_check(args, report)
        run_peers(load_bench(args.dir), args, report)
        return 0


if __name__ == "__main__":
    sys.exit(main())
