#!/usr/bin/env python3
"""Times the peers' DRR gradients and back projections on the views of shell's GPU benchmark.

usage: scripts/gpu-gradient-peers.py DIR [--csv PATH] [--repeats N] [--warmup N]

DIR is what `shell_gpu_bench --export DIR` writes (scripts/gpu-peers.py describes it); its
views.json also holds our per-view device times of the ray gradients (one walk gives the
integrals and their derivatives with respect to every ray: "forward + backward") and of the
adjoint (the back projection of one weight per pixel). Against them, on the same volume and
views:

  nanodrr  the fused Triton renderer, forward alone and forward + backward with respect to the
           camera pose (autograd through its analytic backward; loss = sum of weight x pixel),
           at its default samples per ray and at 500
  astra    ASTRA's cone_vec back projection (BP3D_CUDA) of the same weights into the volume,
           arrays resident on the GPU (linked through DLPack)

Each is the median of --repeats runs after --warmup, per view, all views in one call when they
share a resolution and one view per call. Our times are kernel times (profiling events); the
chain rule from the ray derivatives to a pose (a product of (N, 8) arrays, in PyTorch) is not in
them. The peak GPU memory nanodrr's forward + backward allocated through PyTorch is reported
beside it (ASTRA allocates outside PyTorch).
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import functools
import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import torch

COLUMNS = ["peer", "version", "what", "settings", "views", "peer ms/view", "ours ms/view",
           "peer/ours", "peer peak MiB"]


def load_peers():
    """scripts/gpu-peers.py as a module (its name has a hyphen)."""
    path = Path(__file__).with_name("gpu-peers.py")
    spec = importlib.util.spec_from_file_location("gpu_peers", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def weights_of(view):
    """The weight per pixel the C++ benchmark back-projects: 1 + (i mod 7) / 7, row-major."""
    i = np.arange(view.width * view.height)
    return (1.0 + (i % 7) / 7.0).astype(np.float32).reshape(view.height, view.width)


class Table:
    def __init__(self, csv_file):
        self.csv = csv.writer(csv_file) if csv_file else None
        print("| " + " | ".join(COLUMNS) + " |")
        print("|" + "---|" * len(COLUMNS), flush=True)
        if self.csv:
            self.csv.writerow(COLUMNS)

    def row(self, cells):
        cells = [str(c) for c in cells]
        print("| " + " | ".join(cells) + " |", flush=True)
        if self.csv:
            self.csv.writerow(cells)


def peak_mib(fn):
    if not torch.cuda.is_available():
        return "n/a"
    torch.cuda.synchronize()
    torch.cuda.reset_peak_memory_stats()
    before = torch.cuda.memory_allocated()
    fn()
    torch.cuda.synchronize()
    return f"{(torch.cuda.max_memory_allocated() - before) / 2**20:.0f}"


def nanodrr_rows(peers, bench, ours, args, table):
    peer = peers.Nanodrr(bench)
    for n_samples in dict.fromkeys([peer.default_samples, peers.ISSUE_SAMPLES]):
        default = " (default)" if n_samples == peer.default_samples else ""
        for label, groups in peers.view_groups(bench):
            forward_s, backward_s, peaks = [], [], []
            for views, kernel, _ in peer.calls(groups, n_samples):
                weights = peer.tensor(np.stack([weights_of(v) for v in views]))[:, None]
                forward_s.append(peers.event_seconds(kernel, args.repeats, args.warmup) /
                                 len(views))
                drr, rt_inv = kernel.__defaults__

                def step(drr=drr, rt_inv=rt_inv, weights=weights):
                    pose = rt_inv.clone().requires_grad_()
                    image = drr(peer.subject, pose, n_samples=n_samples, backend=peer.backend)
                    (image * weights).sum().backward()
                    return pose.grad

                backward_s.append(peers.event_seconds(step, args.repeats, args.warmup) /
                                  len(views))
                peaks.append(peak_mib(step))
            settings = f"{peer.backend}, n_samples={n_samples}{default}, {label}"
            n = len(bench.views)
            table.row([peer.name, peer.version, "forward", settings, n,
                       f"{np.mean(forward_s) * 1e3:.3f}", f"{ours['kernel'] * 1e3:.3f}",
                       f"{np.mean(forward_s) / ours['kernel']:.2f}", "n/a"])
            table.row([peer.name, peer.version, "forward + pose backward", settings, n,
                       f"{np.mean(backward_s) * 1e3:.3f}", f"{ours['gradient'] * 1e3:.3f}",
                       f"{np.mean(backward_s) / ours['gradient']:.2f}", max(peaks)])


def astra_rows(peers, bench, ours, args, table):
    peer = peers.Astra(bench)
    astra = peer.astra
    vol_geom = peer.vol_geom()
    for label, groups in peers.view_groups(bench):
        seconds = []
        for views in groups:
            proj_geom = peer.proj_geom(views)
            projector_id = astra.create_projector("cuda3d", proj_geom, vol_geom)
            volume = torch.zeros(bench.mu.shape, device="cuda")
            sino = torch.from_numpy(np.stack([weights_of(v) for v in views], axis=1)).cuda()
            data = [astra.data3d.link("-vol", vol_geom, volume),
                    astra.data3d.link("-sino", proj_geom, sino.contiguous())]
            cfg = astra.astra_dict("BP3D_CUDA")
            cfg["ProjectorId"] = projector_id
            cfg["ReconstructionDataId"] = data[0]
            cfg["ProjectionDataId"] = data[1]
            algorithm_id = astra.algorithm.create(cfg)
            run = functools.partial(astra.algorithm.run, algorithm_id)
            try:
                seconds.append(peers.wall_seconds(run, args.repeats, args.warmup) / len(views))
            finally:
                astra.algorithm.delete(algorithm_id)
                astra.data3d.delete(data)
                astra.projector3d.delete(projector_id)
        table.row([peer.name, peer.version, "back projection (BP3D_CUDA)",
                   f"cone_vec, cuda3d, {label}", len(bench.views),
                   f"{np.mean(seconds) * 1e3:.3f}", f"{ours['adjoint'] * 1e3:.3f}",
                   f"{np.mean(seconds) / ours['adjoint']:.2f}", "n/a (not through PyTorch)"])


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("dir", help="directory holding views.json")
    parser.add_argument("--csv", help="also write the rows as CSV to this path")
    parser.add_argument("--repeats", type=int, default=10, help="timed runs (median)")
    parser.add_argument("--warmup", type=int, default=2, help="untimed runs first")
    args = parser.parse_args()
    sys.stdout.reconfigure(line_buffering=True)
    peers = load_peers()
    bench = peers.load_bench(args.dir)
    meta = json.loads((Path(args.dir) / "views.json").read_text())
    ours = {key: float(np.mean([v[f"ours_{name}_s"] for v in meta["views"]]))
            for key, name in (("kernel", "kernel"), ("gradient", "gradient_kernel"),
                              ("adjoint", "adjoint_kernel"))}
    device = torch.cuda.get_device_name() if torch.cuda.is_available() else "none (CPU only)"
    print(f"device: {device}; torch {torch.__version__}; ours (3D-DDA, OpenCL, kernel ms/view): "
          f"forward {ours['kernel'] * 1e3:.3f}, gradients {ours['gradient'] * 1e3:.3f}, "
          f"adjoint {ours['adjoint'] * 1e3:.3f}")
    with contextlib.ExitStack() as stack:
        csv_file = stack.enter_context(open(args.csv, "w", newline="")) if args.csv else None
        table = Table(csv_file)
        for name, rows in (("nanodrr", nanodrr_rows), ("astra", astra_rows)):
            try:
                rows(peers, bench, ours, args, table)
            except Exception as error:  # noqa: BLE001  # one peer's failure must not stop the other
                print(f"peer {name}: {type(error).__name__}: {error}", flush=True)
            finally:
                peers.sync()
    return 0


if __name__ == "__main__":
    sys.exit(main())
