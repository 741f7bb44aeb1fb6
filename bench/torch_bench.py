"""shellrt.torch against DiffDRR's Siddon renderer and nanodrr's torch backend, on the CPU.

Same run, same poses, same geometry (bench/torch_peers.py maps it onto each peer): a batch of
views of a CT about its centre, forward and forward + backward with respect to the pose, per view.
Each peer's images are compared with ours, which are exact.

    python bench/torch_bench.py data/head-ct.mha [--size 256] [--views 8] [--repeats 3]

Needs shellrt (with the torch extra), diffdrr and nanodrr in one environment.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import statistics
import sys
import time

import numpy as np
import torch

import shellrt
from shellrt.torch import Projector, rigid_pose

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import torch_peers  # noqa: E402


def ring_poses(centre, views, sad):
    """Views on a ring about the z axis through `centre`: camera z towards the centre, camera y
    along world z, the source `sad` mm from the centre."""
    poses = []
    for k in range(views):
        angle = 2 * math.pi * k / views
        to_source = np.array([math.cos(angle), math.sin(angle), 0.0])
        z_axis = -to_source
        y_axis = np.array([0.0, 0.0, 1.0])
        x_axis = np.cross(y_axis, z_axis)
        pose = np.eye(4)
        pose[:3, :3] = np.stack([x_axis, y_axis, z_axis], 1)
        pose[:3, 3] = centre + sad * to_source
        poses.append(pose)
    return torch.tensor(np.stack(poses))


def ours(mu, spacing, sdd, size, delx, poses, repeats):
    projector = Projector(mu, spacing, (0.0, 0.0, 0.0), sdd=sdd, rows=size, cols=size, delx=delx)
    poses = poses.to(torch.float64)

    def forward():
        with torch.no_grad():
            return projector(poses)

    def forward_backward():
        delta = torch.zeros(len(poses), 6, dtype=torch.float64, requires_grad=True)
        moved = poses @ rigid_pose(delta[:, :3], delta[:, 3:])
        projector(moved).sum().backward()

    def median(fn):
        fn()
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t0)
        return statistics.median(times)

    return {"name": "shellrt.torch (exact DDA, double)", "forward_s": median(forward),
            "backward_s": median(forward_backward), "images": forward()[:, 0].numpy()}


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("ct", help="a CT in HU (MetaImage, NRRD, NIfTI)")
    p.add_argument("--size", type=int, default=256, help="detector pixels per side")
    p.add_argument("--views", type=int, default=8, help="poses per batch")
    p.add_argument("--chunk", type=int, default=2,
                   help="poses per peer call (their memory grows with the batch)")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--samples", type=int, default=500, help="nanodrr's samples per ray")
    a = p.parse_args()
    torch.set_num_threads(os.cpu_count() or 1)

    ct = shellrt.read_volume(a.ct)
    mu = np.clip((ct.array + 1000.0) / 1000.0, 0, None).astype(np.float32) * shellrt.MU_WATER
    spacing = tuple(float(s) for s in ct.spacing)
    z, y, x = mu.shape
    centre = np.array([spacing[0] * (x - 1) / 2, spacing[1] * (y - 1) / 2, spacing[2] * (z - 1) / 2])
    sad, sdd = 600.0, 900.0
    extent = max(spacing[0] * x, spacing[1] * y, spacing[2] * z)
    delx = 1.1 * extent * sdd / sad / a.size
    poses = ring_poses(centre, a.views, sad)

    print(f"CPU: {platform.processor() or platform.machine()}, {os.cpu_count()} cores; torch "
          f"{torch.__version__}, {torch.get_num_threads()} threads")
    print(f"CT {x}x{y}x{z}, spacing {spacing} mm; {a.views} views of {a.size}^2, "
          f"SAD {sad:g} mm, SDD {sdd:g} mm, pixel {delx:.3f} mm; median of {a.repeats}\n")

    rows = [ours(mu, spacing, sdd, a.size, delx, poses, a.repeats)]
    chunks = [poses[i:i + a.chunk] for i in range(0, a.views, a.chunk)]
    for timer, kwargs in ((torch_peers.diffdrr_time, {}),
                          (torch_peers.nanodrr_time, {"samples": a.samples})):
        parts = [timer(mu, spacing, sdd, a.size, a.size, delx, c, a.repeats, **kwargs)
                 for c in chunks]
        rows.append({"name": parts[0]["name"] + (f" ({a.samples} samples)" if kwargs else ""),
                     "forward_s": sum(r["forward_s"] for r in parts),
                     "backward_s": sum(r["backward_s"] for r in parts),
                     "images": np.concatenate([r["images"] for r in parts])})

    exact = rows[0]["images"]
    print("| renderer | forward ms/view | forward + pose backward ms/view | ours faster (fwd / fwd+bwd) "
          "| worst / mean error vs exact |")
    print("|---|---:|---:|---:|---:|")
    for r in rows:
        f = 1000 * r["forward_s"] / a.views
        b = 1000 * r["backward_s"] / a.views
        error = np.abs(r["images"] - exact) / exact.max()
        print(f"| {r['name']} | {f:.1f} | {b:.1f} | {r['forward_s'] / rows[0]['forward_s']:.2f}× / "
              f"{r['backward_s'] / rows[0]['backward_s']:.2f}× | {100 * error.max():.3f} % / "
              f"{100 * error.mean():.4f} % |")


if __name__ == "__main__":
    main()
