"""SIRT: a CT reconstructed from its own exact DRRs with shellrt's matched projector pair.

The forward projector is shellrt.trace over the exact 3D-DDA, its adjoint shellrt.backproject;
SIRT iterates x <- x + C A^T R (b - A x), with R and C the inverse row and column sums of A
(each ray's length in the volume, each voxel's summed length over the rays). Prints the relative
error of the reconstruction and of its projections as it goes.

    python examples/python/sirt.py [CT.mha] [--shrink 4] [--views 60] [--size 64] [--steps 40]

Without a CT it reconstructs the embedded thorax phantom.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

import shellrt


def cone_rays(centre, views, size, sad, sdd, delx):
    """Rays (views * size^2, 8) from sources on a ring about the z axis through `centre` to a flat
    detector's pixel centres, t from 0 (source) to 1 (pixel)."""
    rays = []
    u = (np.arange(size) - (size - 1) / 2) * delx
    uu, vv = np.meshgrid(u, u)
    for k in range(views):
        angle = 2 * math.pi * k / views
        towards = -np.array([math.cos(angle), math.sin(angle), 0.0])
        across = np.cross([0.0, 0.0, 1.0], towards)
        source = centre - sad * towards
        pixels = (source + sdd * towards + uu[..., None] * across
                  + vv[..., None] * np.array([0.0, 0.0, 1.0]))
        d = (pixels - source).reshape(-1, 3)
        r = np.zeros((d.shape[0], 8))
        r[:, :3], r[:, 3:6], r[:, 7] = source, d, 1.0
        rays.append(r)
    return np.concatenate(rays)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("ct", nargs="?", help="a CT in HU; the embedded phantom without one")
    p.add_argument("--shrink", type=int, default=4, help="average blocks of this many voxels")
    p.add_argument("--views", type=int, default=60)
    p.add_argument("--size", type=int, default=64, help="detector pixels per side")
    p.add_argument("--steps", type=int, default=40)
    a = p.parse_args()

    ct = shellrt.read_volume(a.ct) if a.ct else shellrt.phantom()
    mu = np.clip((ct.array + 1000.0) / 1000.0, 0, None) * shellrt.MU_WATER
    s = a.shrink
    z, y, x = (n // s for n in mu.shape)
    truth = mu[: z * s, : y * s, : x * s].reshape(z, s, y, s, x, s).mean(axis=(1, 3, 5))
    spacing = tuple(sp * s for sp in ct.spacing)
    origin = tuple(o + (s - 1) * sp / 2 for o, sp in zip(ct.origin, ct.spacing))
    shape = truth.shape
    centre = np.array([o + sp * (n - 1) / 2 for o, sp, n in zip(origin, spacing, (x, y, z))])
    extent = max(sp * n for sp, n in zip(spacing, (x, y, z)))
    sad, sdd = 600.0, 900.0
    rays = cone_rays(centre, a.views, a.size, sad, sdd, 1.2 * extent * sdd / sad / a.size)

    def forward(volume):
        v = shellrt.Volume(volume.astype(np.float32), spacing, origin)
        return shellrt.trace(v, rays, structure="dda", hu_conversion="none").astype(np.float64)

    def adjoint(weights):
        return shellrt.backproject(rays, weights, shape, spacing, origin)

    b = forward(truth)
    row = forward(np.ones(shape))
    col = adjoint(np.ones(len(rays)))
    r_inv = np.where(row > 0, 1 / np.maximum(row, 1e-12), 0)
    c_inv = np.where(col > 0, 1 / np.maximum(col, 1e-12), 0)
    print(f"volume {x}x{y}x{z} ({spacing[0]:.2f}, {spacing[1]:.2f}, {spacing[2]:.2f}) mm, "
          f"{a.views} views of {a.size}^2: {len(rays)} rays")
    recon = np.zeros(shape)
    for step in range(a.steps):
        residual = b - forward(recon)
        recon = np.clip(recon + c_inv * adjoint(r_inv * residual), 0, None)
        if step % 5 == 0 or step == a.steps - 1:
            err = np.linalg.norm(recon - truth) / np.linalg.norm(truth)
            res = np.linalg.norm(residual) / np.linalg.norm(b)
            print(f"step {step:3d}  volume error {err:.4f}  projection residual {res:.4f}")


if __name__ == "__main__":
    main()
