#!/usr/bin/env python3
"""Times shellrt.torch's LabelProjector (Shell over a label map's lossless BSP) against the
density Projector (the 3D-DDA) run once per label's mask, on the same poses, in one run.

usage: scripts/torch-label-bench.py LABELS [--size N] [--views N] [--repeat N]

LABELS: a label map shellrt reads (libcgal-demo's liver.inr.gz, which scripts/fetch-data brings).
The views: --views poses about the volume's centre, the source 600 mm from it, the detector
--size^2 pixels of 0.8 mm, 1000 mm from the source. Per view, the median of --repeat calls of

  forward             projected masks of every label, no gradient
  forward + backward  the same with the pose's gradient of sum(weight x pixel)

for LabelProjector (one walk gives every label) and for one Projector per label mask (one DDA walk
per label; their masks' sums are the same lengths). It checks that the two agree on every pixel
and that the pose gradients agree, and prints a markdown table with the machine's CPU.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import statistics
import time

import numpy as np
import torch

import shellrt
from shellrt.torch import LabelProjector, Projector, rigid_pose


def cpu_name() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def timed(call, repeat):
    out, times = None, []
    for _ in range(repeat):
        start = time.perf_counter()
        out = call()
        times.append(time.perf_counter() - start)
    return out, statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("labels")
    parser.add_argument("--size", type=int, default=256)
    parser.add_argument("--views", type=int, default=4)
    parser.add_argument("--repeat", type=int, default=3)
    a = parser.parse_args()

    v = shellrt.read_volume(a.labels)
    labels = torch.from_numpy(np.ascontiguousarray(v.array).astype(np.int32))
    spacing, origin = tuple(v.spacing), tuple(v.origin)
    centre = [o + s * (n - 1) / 2 for o, s, n in zip(origin, spacing, labels.shape[::-1])]
    geometry = dict(sdd=1000.0, rows=a.size, cols=a.size, delx=0.8)

    start = time.perf_counter()
    ours = LabelProjector(labels, spacing, origin, **geometry)
    build_labels = time.perf_counter() - start
    values = ours.label_values
    start = time.perf_counter()
    peers = [Projector((labels == l).to(torch.float32), spacing, origin, **geometry)
             for l in values]
    build_masks = time.perf_counter() - start

    rows = []
    worst_value = worst_gradient = 0.0
    for k in range(a.views):
        angle = 2 * math.pi * k / a.views
        # The camera's +z (towards the detector) is the world's +y, from 600 mm before the centre,
        # turned about the world z.
        rotation = torch.tensor([[-math.pi / 2, 0.0, 0.0]], dtype=torch.float64)
        turn = rigid_pose(torch.tensor([[0.0, 0.0, angle]], dtype=torch.float64),
                          torch.zeros(1, 3, dtype=torch.float64))
        camera = rigid_pose(rotation, torch.tensor([[0.0, -600.0, 0.0]], dtype=torch.float64))
        shift = rigid_pose(torch.zeros(1, 3, dtype=torch.float64),
                           torch.tensor([centre], dtype=torch.float64))
        pose = shift @ turn @ camera
        weights = torch.rand(1, len(values), a.size, a.size, dtype=torch.float64,
                             generator=torch.Generator().manual_seed(k))

        def masks_label():
            return ours(pose)

        def masks_peer():
            return torch.cat([p(pose) for p in peers], 1)

        def gradient(f):
            def call():
                t = torch.zeros(1, 3, dtype=torch.float64, requires_grad=True)
                out = f(rigid_pose(torch.zeros(1, 3, dtype=torch.float64), t) @ pose)
                (out * weights).sum().backward()
                return out.detach(), t.grad
            return call

        def f_label(p):
            return ours(p)

        def f_peer(p):
            return torch.cat([q(p) for q in peers], 1)

        a_label, t_label = timed(masks_label, a.repeat)
        a_peer, t_peer = timed(masks_peer, a.repeat)
        (g_out_label, g_label), tg_label = timed(gradient(f_label), a.repeat)
        (g_out_peer, g_peer), tg_peer = timed(gradient(f_peer), a.repeat)
        worst_value = max(worst_value, float((a_label - a_peer).abs().max()))
        worst_gradient = max(worst_gradient, float(
            ((g_label - g_peer).abs() / (1.0 + g_peer.abs())).max()))
        covered = float((a_label.sum(1) > 0).to(torch.float64).mean())
        rows.append((k, t_label, t_peer, tg_label, tg_peer, covered))

    print(f"# LabelProjector vs one Projector per label mask ({os.cpu_count()} cores: {cpu_name()})")
    print()
    print(f"{a.labels}: {tuple(labels.shape[::-1])} voxels, labels {values}; {a.views} views of "
          f"{a.size}^2; LabelProjector built in {build_labels:.2f} s ({ours.regions} regions), "
          f"the {len(values)} mask Projectors in {build_masks:.2f} s")
    print()
    print("| view | pixels crossing | forward, labels (s) | forward, masks (s) | ratio "
          "| fwd+bwd, labels (s) | fwd+bwd, masks (s) | ratio |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|")
    for k, tl, tp, gl, gp, covered in rows:
        print(f"| {k} | {100 * covered:.0f} % | {tl:.3f} | {tp:.3f} | {tp / tl:.2f}x | {gl:.3f} "
              f"| {gp:.3f} | {gp / gl:.2f}x |")
    print()
    print(f"largest |length difference| {worst_value:.3g} mm; largest pose-gradient difference "
          f"{worst_gradient:.3g} (relative to 1 + |gradient|)")


if __name__ == "__main__":
    main()
