#!/usr/bin/env python3
"""Times nanodrr's per-class rendering of a label map beside our exact per-label chord lengths.

usage: scripts/gpu-label-peers.py DIR [--csv PATH] [--repeats N] [--warmup N]
                                      [--nanodrr-samples N ...]

DIR is written by `shell_gpu_bench --volume LABELS.mha --labels --export DIR`:

    {"dims", "spacing", "origin": as scripts/gpu-peers.py's, "channels": "channels.raw",
     "labels": [l0, l1, ...],
     "views": [{"source", "center", "u", "v", "resolution", "center_px": as gpu-peers.py's,
                "lengths": "lengths-0.raw",
                "ours": {"3D-DDA": {"kernel_s": float, "total_s": float}, "Shell": {...}, ...}}]}

channels.raw is float32 (numpy shape (nz, ny, nx)): each voxel's channel c, whose label is
labels[c]. It is the label map remapped to 0..C-1, the map our structures trace: nanodrr renders
max label + 1 channels, which for a map holding 0, 84, 85, 127 and 255 would be 256.
lengths-N.raw is float32 (H, W, C): the exact chord length in mm of each pixel's ray through the
voxels of each channel (the 3D-DDA's on the device, equal to Shell's bit for bit).

nanodrr is gpu-peers.py's (the same camera mapping onto nanodrr, settings and timing: its default
samples per ray and 500, all views in one call and one view per call, CUDA events) over a subject
whose density is 1 everywhere, read raw (convert_to_mu=False, so no HU conversion: each sample adds
its step in mm), with channels.raw as its labelmap and hard labels (soft_labels=False, the
default). Its channel c is then the sampled length of the ray where the nearest voxel is of
channel c; the volume's box ends in trilinear ramps whose integral is the chord through it.

"kernel" has everything resident on the GPU. "kernel+transfer": nanodrr's uploads the labelmap
(float32, as nanodrr's Subject.from_images holds it) from host memory and downloads every channel
inside the timed region, the density of ones staying on the device (a constant, not data); ours is
the whole call, rays made on the host, uploaded, traced and the lengths read back, the structure
staying on the device. Ours are each view's medians from views.json, averaged over the views.

Errors per label, all views pooled, over the label's body pixels (our length >= 0.1 x that view's
largest length of the label): the median of nanodrr / ours, the mean and largest relative error,
the mean and largest absolute error in mm; and the largest absolute error over every pixel.

The Markdown tables go to stdout; --csv writes every number as a row (table, settings, subject,
metric, value).
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import dataclasses
import importlib.util
import json
import statistics
import sys
from pathlib import Path

import numpy as np
import torch


def _gpu_peers():
    """scripts/gpu-peers.py as a module (its name is no identifier, so no plain import)."""
    path = Path(__file__).with_name("gpu-peers.py")
    spec = importlib.util.spec_from_file_location("gpu_peers", path)
    module = importlib.util.module_from_spec(spec)
    # Its dataclasses look their module up by name while it runs.
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


peers = _gpu_peers()

TARGET = 3.0  # issue 30: our label channels >= 3x nanodrr's per-class rendering (kernel)


@dataclasses.dataclass
class LabelBench:
    channels: np.ndarray  # (nz, ny, nx) float32, 0..C-1
    labels: list[int]  # labels[c]: channel c's label
    spacing: np.ndarray
    origin: np.ndarray
    views: list  # gpu-peers.py's View, exact holding the lengths as (C, H, W)
    ours: list[dict]  # per view: structure -> {"kernel_s", "total_s"}
    device: str


def load(directory):
    directory = Path(directory)
    meta = json.loads((directory / "views.json").read_text())
    nx, ny, nz = meta["dims"]
    channels = np.fromfile(directory / meta["channels"], dtype="<f4").reshape(nz, ny, nx)
    count = len(meta["labels"])
    views, ours = [], []
    for entry in meta["views"]:
        width, height = entry["resolution"]
        lengths = np.fromfile(directory / entry["lengths"], dtype="<f4")
        views.append(
            peers.View(
                source=peers.vec(entry["source"]),
                center=peers.vec(entry["center"]),
                u=peers.vec(entry["u"]),
                v=peers.vec(entry["v"]),
                width=width,
                height=height,
                c0=float(entry["center_px"][0]),
                r0=float(entry["center_px"][1]),
                exact=lengths.reshape(height, width, count).transpose(2, 0, 1),
                ours_kernel_s=None,
                ours_total_s=None,
            )
        )
        ours.append(entry["ours"])
    return LabelBench(
        channels,
        meta["labels"],
        peers.vec(meta["spacing"]),
        peers.vec(meta["origin"]),
        views,
        ours,
        meta.get("device", "?"),
    )


class NanodrrLabels(peers.Nanodrr):
    """gpu-peers.py's nanodrr over a density of ones with the label map as its labelmap."""

    def __init__(self, bench):
        ones = np.ones_like(bench.channels)
        super().__init__(peers.Bench(ones, bench.spacing, bench.origin, bench.views))
        self.host_labels = torch.from_numpy(bench.channels)
        # In place of the parent's empty labelmap; n_classes is what the renderer reads.
        self.subject.label = self.host_labels.to(self.device)[None, None]
        self.subject.n_classes = len(bench.labels)

    def calls(self, groups, n_samples):
        """The parent's kernel calls; the host call uploads the labelmap and returns every
        channel, (C, H, W) per view."""
        for views, kernel, _ in super().calls(groups, n_samples):

            def host(kernel=kernel):
                self.subject.label = self.host_labels.to(self.device)[None, None]
                return list(kernel().cpu().numpy())

            yield views, kernel, host


@dataclasses.dataclass
class LabelErrors:
    pixels: int
    median_ratio: float
    mean: float
    max: float
    mean_mm: float
    max_mm: float
    max_mm_anywhere: float


def label_errors(images, views, channel):
    ratios, absolute, anywhere = [], [], 0.0
    for image, view in zip(images, views):
        exact = view.exact[channel].astype(np.float64)
        peer = image[channel].astype(np.float64)
        anywhere = max(anywhere, float(np.abs(peer - exact).max()))
        if exact.max() <= 0.0:
            continue
        body = exact >= peers.BODY_FRACTION * exact.max()
        ratios.append(peer[body] / exact[body])
        absolute.append(np.abs(peer[body] - exact[body]))
    ratio, absolute = np.concatenate(ratios), np.concatenate(absolute)
    error = np.abs(ratio - 1.0)
    return LabelErrors(
        ratio.size,
        float(np.median(ratio)),
        float(error.mean()),
        float(error.max()),
        float(absolute.mean()),
        float(absolute.max()),
        anywhere,
    )


class Tables:
    """Markdown on stdout, each table's header before its first row; every number to the CSV."""

    def __init__(self, csv_file):
        self.csv = csv.writer(csv_file) if csv_file else None
        self.csv_file = csv_file
        if self.csv:
            self.csv.writerow(["table", "settings", "subject", "metric", "value"])

    def table(self, title, columns):
        print(f"\n{title}\n\n| " + " | ".join(columns) + " |\n|" + "---|" * len(columns))

    def row(self, cells):
        print("| " + " | ".join(cells) + " |", flush=True)

    def value(self, table, settings, subject, metric, value):
        if self.csv:
            self.csv.writerow([table, settings, subject, metric, f"{value:.6g}"])
            self.csv_file.flush()


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("dir", help="directory holding views.json")
    parser.add_argument("--csv", help="also write every number as CSV to this path")
    parser.add_argument("--repeats", type=int, default=10, help="timed runs (median)")
    parser.add_argument("--warmup", type=int, default=2, help="untimed runs first")
    parser.add_argument(
        "--nanodrr-samples", type=int, nargs="*", default=[], help="further samples per ray"
    )
    args = parser.parse_args()
    sys.stdout.reconfigure(line_buffering=True)

    bench = load(args.dir)
    structures = list(bench.ours[0])
    ours = {
        name: {
            key: statistics.fmean(view[name][key] for view in bench.ours)
            for key in ("kernel_s", "total_s")
        }
        for name in structures
    }
    device = torch.cuda.get_device_name() if torch.cuda.is_available() else "none (CPU only)"
    nz, ny, nx = bench.channels.shape
    print(
        f"torch device: {device}; torch {torch.__version__}; ours on {bench.device}\n"
        f"label map {nx}x{ny}x{nz}, labels {bench.labels} remapped to channels "
        f"0..{len(bench.labels) - 1}; {len(bench.views)} views of "
        f"{bench.views[0].width}x{bench.views[0].height}",
        flush=True,
    )
    with contextlib.ExitStack() as stack:
        csv_file = stack.enter_context(open(args.csv, "w", newline="")) if args.csv else None
        out = Tables(csv_file)
        out.table(
            f"Times per view (nanodrr {peers.version_of('nanodrr')}; ours OpenCL)",
            ["renderer", "settings", "views", "kernel ms/view", "kernel+transfer ms/view"],
        )
        for name, times in ours.items():
            count = str(len(bench.views))
            out.row(["ours", name, count, peers.ms(times["kernel_s"]), peers.ms(times["total_s"])])
            out.value("times", "ours", name, "kernel ms/view", times["kernel_s"] * 1e3)
            out.value("times", "ours", name, "kernel+transfer ms/view", times["total_s"] * 1e3)
        measurements = []
        try:
            for m in NanodrrLabels(bench).run(args):
                out.row(["nanodrr", m.settings, str(len(m.views)), peers.ms(m.kernel_s),
                         peers.ms(m.total_s)])
                out.value("times", m.settings, "nanodrr", "kernel ms/view", m.kernel_s * 1e3)
                total_ms = m.total_s * 1e3
                out.value("times", m.settings, "nanodrr", "kernel+transfer ms/view", total_ms)
                measurements.append(m)
        except Exception as error:  # noqa: BLE001  # the settings measured before it still count
            print(f"\nnanodrr: {type(error).__name__}: {error}", flush=True)

        out.table(
            f"nanodrr's time over ours (target: kernel >= {TARGET:g}x)",
            ["nanodrr settings", "ours", "kernel", "kernel+transfer", "kernel target"],
        )
        for m in measurements:
            for name, times in ours.items():
                kernel = m.kernel_s / times["kernel_s"]
                total = m.total_s / times["total_s"]
                met = "met" if kernel >= TARGET else "missed"
                out.row([m.settings, name, f"{kernel:.2f}x", f"{total:.2f}x", met])
                out.value("ratios", m.settings, name, "kernel nanodrr/ours", kernel)
                out.value("ratios", m.settings, name, "kernel+transfer nanodrr/ours", total)

        out.table(
            "nanodrr's channels against our exact lengths (body: ours >= "
            f"{peers.BODY_FRACTION:g} x the view's largest of the label)",
            [
                "nanodrr settings",
                "label",
                "body pixels",
                "median ratio",
                "err mean",
                "err max",
                "abs mean mm",
                "abs max mm",
                "abs max mm, every pixel",
            ],
        )
        for m in measurements:
            for channel, label in enumerate(bench.labels):
                e = label_errors(m.images, m.views, channel)
                out.row(
                    [
                        m.settings,
                        str(label),
                        str(e.pixels),
                        f"{e.median_ratio:.4f}",
                        f"{e.mean:.2e}",
                        f"{e.max:.2e}",
                        f"{e.mean_mm:.3f}",
                        f"{e.max_mm:.3f}",
                        f"{e.max_mm_anywhere:.3f}",
                    ]
                )
                for metric, value in dataclasses.asdict(e).items():
                    out.value("errors", m.settings, f"label {label}", metric, value)
    return 0


if __name__ == "__main__":
    sys.exit(main())
