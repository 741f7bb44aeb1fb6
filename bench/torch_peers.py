"""Timing adapters for two PyTorch DRR peers: DiffDRR (Siddon) and nanodrr (torch backend).

Both functions render OUR geometry, so their images and timings compare like for like:

* Camera frame: X-ray source at the origin, flat detector in the plane z = sdd.
  Pixel (r, c) is centred at x = (c - (cols-1)/2)*delx, y = (r - (rows-1)/2)*delx.
* `poses[b]` (4x4) maps camera-frame points to world mm.
* volume_zyx[k, j, i] has its centre at world (i*sx, j*sy, k*sz).
* DRR value = integral of the volume along source -> pixel centre, in value x mm.

The backward timing differentiates images.sum() with respect to a 6-vector per view
(three Euler angles, three translations) that perturbs each pose in its camera frame;
at zero it reproduces `poses` exactly, so forward images are those of `poses`.

Importing this module has no side effects; `python torch_peers.py` runs `verify()`.
"""

from __future__ import annotations

import statistics
import time

import numpy as np
import torch


# ----------------------------------------------------------------------------------------
# Shared helpers
# ----------------------------------------------------------------------------------------

def _perturbation(delta: torch.Tensor) -> torch.Tensor:
    """(B,6) [rx, ry, rz, tx, ty, tz] -> (B,4,4) rigid matrix Rz @ Ry @ Rx with translation.

    Euler angles rather than an axis-angle exponential map: their gradient is finite at
    zero (Rodrigues divides by |w|), and zero is exactly where we differentiate.
    """
    rx, ry, rz, tx, ty, tz = delta.unbind(-1)
    one, zero = torch.ones_like(rx), torch.zeros_like(rx)
    cx, sx, cy, sy, cz, sz = rx.cos(), rx.sin(), ry.cos(), ry.sin(), rz.cos(), rz.sin()
    Rx = torch.stack([one, zero, zero, zero, cx, -sx, zero, sx, cx], -1).view(-1, 3, 3)
    Ry = torch.stack([cy, zero, sy, zero, one, zero, -sy, zero, cy], -1).view(-1, 3, 3)
    Rz = torch.stack([cz, -sz, zero, sz, cz, zero, zero, zero, one], -1).view(-1, 3, 3)
    top = torch.cat([Rz @ Ry @ Rx, torch.stack([tx, ty, tz], -1)[..., None]], dim=-1)
    bottom = torch.tensor([0.0, 0.0, 0.0, 1.0], dtype=delta.dtype).expand(len(delta), 1, 4)
    return torch.cat([top, bottom], dim=1)


def _time_peer(name: str, render, poses: torch.Tensor, repeats: int) -> dict:
    """Median-time `render(pose_matrices) -> (B,rows,cols) tensor`, forward and forward+backward."""
    torch.set_num_threads(2)
    poses = poses.detach().to(torch.float32)

    def forward():
        with torch.no_grad():
            return render(poses @ _perturbation(torch.zeros(len(poses), 6)))

    def forward_backward():
        delta = torch.zeros(len(poses), 6, requires_grad=True)
        render(poses @ _perturbation(delta)).sum().backward()
        return delta.grad

    def median_seconds(fn):
        fn()  # warm-up: first-call allocations and lazy initialisation
        samples = []
        for _ in range(max(1, repeats)):
            t0 = time.perf_counter()
            fn()
            samples.append(time.perf_counter() - t0)
        return statistics.median(samples)

    images = forward().to(torch.float64).numpy()
    return {
        "name": name,
        "forward_s": median_seconds(forward),
        "backward_s": median_seconds(forward_backward),
        "images": images,
    }


def _voxel_to_world(spacing_xyz) -> np.ndarray:
    """Voxel index (i, j, k) -> world mm, with voxel 0's centre at the origin."""
    return np.diag([float(s) for s in spacing_xyz] + [1.0])


# ----------------------------------------------------------------------------------------
# DiffDRR
# ----------------------------------------------------------------------------------------

def _diffdrr_renderer(volume_zyx, spacing_xyz, sdd, rows, cols, delx):
    from diffdrr.drr import DRR
    from diffdrr.pose import RigidTransform
    from torchio import ScalarImage, Subject

    # diffdrr.data.read() would rescale the data as HU -> [0, 1] "density" and re-centre the
    # volume on its isocentre; we build the torchio Subject ourselves to keep the raw values
    # and our affine. torchio stores data as (C, i, j, k), so our (k, j, i) array is transposed.
    data = torch.from_numpy(np.ascontiguousarray(volume_zyx, dtype=np.float32).transpose(2, 1, 0))[None]
    image = ScalarImage(tensor=data, affine=_voxel_to_world(spacing_xyz))
    subject = Subject(
        volume=image,
        density=image,
        mask=None,
        orientation=None,
        reorient=torch.eye(4),  # no C-arm frame change: the pose is the whole extrinsic
        fiducials=None,
    )
    # voxel_shift=0.5: the affine maps integer indices to voxel CENTRES (NIfTI convention).
    drr = DRR(subject, sdd=sdd, height=rows, width=cols, delx=delx, dely=delx,
              x0=0.0, y0=0.0, reverse_x_axis=True, renderer="siddon", voxel_shift=0.5)

    # DiffDRR's camera frame (reverse_x_axis=True, x0=y0=0) puts pixel (r, c) at
    # (-(c-(cols-1)/2)*delx, -(r-(rows-1)/2)*delx, sdd): both in-plane axes point the other
    # way from ours. A 180-degree turn about z maps their frame onto ours, so we hand it
    # pose @ diag(-1,-1,1,1), a proper rotation, and the image needs no flipping.
    flip = torch.diag(torch.tensor([-1.0, -1.0, 1.0, 1.0]))

    # Scaling: none. Siddon multiplies each intersection length (in ray parameter units)
    # by the source->pixel distance in world mm, which is already value x mm.
    def render(pose_matrices):
        return drr(RigidTransform(pose_matrices @ flip))[:, 0]

    return render


def diffdrr_time(volume_zyx, spacing_xyz, sdd, rows, cols, delx, poses, repeats) -> dict:
    """Time DiffDRR's Siddon renderer (exact ray-voxel intersection lengths, nearest lookup)."""
    render = _diffdrr_renderer(volume_zyx, spacing_xyz, sdd, rows, cols, delx)
    return _time_peer("diffdrr-siddon", render, poses, repeats)


# ----------------------------------------------------------------------------------------
# nanodrr
# ----------------------------------------------------------------------------------------

def _nanodrr_renderer(volume_zyx, spacing_xyz, sdd, rows, cols, delx, samples):
    from nanodrr.data import Subject
    from nanodrr.drr import DRR
    from torchio import ScalarImage

    data = torch.from_numpy(np.ascontiguousarray(volume_zyx, dtype=np.float32).transpose(2, 1, 0))[None]
    # convert_to_mu=False: otherwise the values are treated as HU and mapped to 1/mm.
    subject = Subject.from_images(ScalarImage(tensor=data, affine=_voxel_to_world(spacing_xyz)),
                                  convert_to_mu=False)
    # nanodrr's pinhole camera already matches ours with x0 = y0 = 0: the detector is
    # z = sdd, pixel (r, c) sits at ((c+0.5-cols/2)*delx, (r+0.5-rows/2)*delx), and the
    # extrinsic it takes (rt_inv) is camera -> world. So our poses go in unchanged.
    drr = DRR.from_carm_intrinsics(sdd, delx, delx, 0.0, 0.0, rows, cols, dtype=torch.float32)

    # Scaling: none. The midpoint-rule step is the ray's clipped length in mm / samples,
    # so the sum is already value x mm. backend="torch" forces the grid_sample path
    # (Triton is CUDA-only anyway; "auto" would also pick torch on CPU).
    def render(pose_matrices):
        return drr(subject, pose_matrices, n_samples=samples, backend="torch")[:, 0]

    return render


def nanodrr_time(volume_zyx, spacing_xyz, sdd, rows, cols, delx, poses, repeats, samples=500) -> dict:
    """Time nanodrr's pure-torch ray marcher (trilinear, `samples` points per clipped ray)."""
    render = _nanodrr_renderer(volume_zyx, spacing_xyz, sdd, rows, cols, delx, samples)
    return _time_peer(f"nanodrr-torch-{samples}", render, poses, repeats)


# ----------------------------------------------------------------------------------------
# Verification against references computed here, independently of either package
# ----------------------------------------------------------------------------------------

def _rays(sdd, rows, cols, delx, pose):
    """World-space source (3,) and pixel centres (rows*cols, 3) for one pose, float64."""
    r, c = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    cam = np.stack([(c - (cols - 1) / 2) * delx, (r - (rows - 1) / 2) * delx,
                    np.full(r.shape, float(sdd))], -1).reshape(-1, 3)
    pose = np.asarray(pose, dtype=np.float64)
    return pose[:3, 3], cam @ pose[:3, :3].T + pose[:3, 3]


def reference_exact(volume_zyx, spacing_xyz, sdd, rows, cols, delx, pose):
    """Exact line integral of the piecewise-constant (nearest-voxel) volume, source -> pixel.

    Splits each ray at every voxel-boundary crossing in [0, 1] and sums value x length,
    looking each piece up at its midpoint.
    """
    vol = np.asarray(volume_zyx, dtype=np.float64)
    D, H, W = vol.shape
    sp = np.asarray(spacing_xyz, dtype=np.float64)
    src, tgt = _rays(sdd, rows, cols, delx, pose)
    # Boundaries between voxels sit at half-integer indices.
    planes = [(np.arange(n + 1) - 0.5) * s for n, s in zip((W, H, D), sp)]
    out = np.zeros(len(tgt))
    for n, t in enumerate(tgt):
        d = t - src
        alphas = [np.array([0.0, 1.0])]
        for a in range(3):
            if abs(d[a]) > 1e-12:
                al = (planes[a] - src[a]) / d[a]
                alphas.append(al[(al > 0) & (al < 1)])
        al = np.unique(np.concatenate(alphas))
        mid = src + 0.5 * (al[:-1] + al[1:])[:, None] * d
        idx = np.rint(mid / sp).astype(int)
        ok = np.all((idx >= 0) & (idx < (W, H, D)), axis=1)
        seg = np.diff(al) * np.linalg.norm(d)
        out[n] = np.sum(vol[idx[ok, 2], idx[ok, 1], idx[ok, 0]] * seg[ok])
    return out.reshape(rows, cols)


def reference_sampled(volume_zyx, spacing_xyz, sdd, rows, cols, delx, pose, n=20000, mode="nearest"):
    """Midpoint-rule integral with `n` samples over the whole source -> pixel segment.

    mode="trilinear" interpolates between voxel centres and fades to zero over the half
    voxel outside the volume (zero padding), the field nanodrr's grid_sample integrates.
    """
    vol = np.asarray(volume_zyx, dtype=np.float64)
    D, H, W = vol.shape
    sp = np.asarray(spacing_xyz, dtype=np.float64)
    src, tgt = _rays(sdd, rows, cols, delx, pose)
    t = (np.arange(n) + 0.5) / n
    padded = np.pad(vol, 1)  # zero ring so that out-of-range neighbours read 0
    out = np.zeros(len(tgt))
    for m, g in enumerate(tgt):
        d = g - src
        ijk = (src + t[:, None] * d) / sp  # continuous voxel index (i, j, k)
        if mode == "nearest":
            idx = np.rint(ijk).astype(int)
            ok = np.all((idx >= 0) & (idx < (W, H, D)), axis=1)
            vals = np.zeros(n)
            vals[ok] = vol[idx[ok, 2], idx[ok, 1], idx[ok, 0]]
        else:
            ijk = np.clip(ijk + 1.0, 0.0, np.array([W, H, D]) + 1.0)  # index into `padded`
            i0 = np.minimum(np.floor(ijk).astype(int), np.array([W, H, D]))
            f = ijk - i0
            vals = np.zeros(n)
            for dz in (0, 1):
                for dy in (0, 1):
                    for dx in (0, 1):
                        w = ((f[:, 0] if dx else 1 - f[:, 0]) * (f[:, 1] if dy else 1 - f[:, 1])
                             * (f[:, 2] if dz else 1 - f[:, 2]))
                        vals += w * padded[i0[:, 2] + dz, i0[:, 1] + dy, i0[:, 0] + dx]
        out[m] = vals.sum() * np.linalg.norm(d) / n
    return out.reshape(rows, cols)


def _look_at(source, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """Camera-to-world pose with the source at `source` and the optical (z) axis at `target`."""
    source, target = np.asarray(source, float), np.asarray(target, float)
    z = target - source
    z /= np.linalg.norm(z)
    x = np.cross(np.asarray(up, float), z)
    x /= np.linalg.norm(x)
    pose = np.eye(4)
    pose[:3, :3] = np.stack([x, np.cross(z, x), z], axis=1)
    pose[:3, 3] = source
    return pose


def verify(rows=24, cols=20, repeats=1):
    """Compare both peers with the references on a small anisotropic box phantom."""
    D, H, W = 20, 24, 28
    spacing = (1.3, 0.9, 1.7)  # (sx, sy, sz) mm
    vol = np.zeros((D, H, W), np.float32)
    vol[2:18, 3:21, 4:25] = 1.0
    vol[5:12, 6:14, 8:15] = 2.5
    vol[10:17, 12:20, 15:22] = 4.0
    vol[3:6, 15:19, 5:9] = 7.0
    centre = (np.array([W, H, D]) - 1) / 2 * np.array(spacing)
    sdd, delx = 400.0, 0.9
    # Two oblique views with the volume between source and detector; the second is
    # rolled about its axis so that x/y mix-ups cannot cancel out.
    p0 = _look_at(centre + [-190.0, -60.0, 45.0], centre)
    p1 = _look_at(centre + [70.0, 170.0, -80.0], centre + [2.0, -3.0, 1.5], up=(1.0, 0.3, 0.2))
    poses = torch.tensor(np.stack([p0, p1]), dtype=torch.float32)

    geom = (vol, spacing, sdd, rows, cols, delx)
    exact = np.stack([reference_exact(*geom, p) for p in poses.numpy()])
    near = np.stack([reference_sampled(*geom, p, mode="nearest") for p in poses.numpy()])
    tri = np.stack([reference_sampled(*geom, p, mode="trilinear") for p in poses.numpy()])

    def rel(a, b):  # max abs error relative to the reference's peak
        return float(np.abs(a - b).max() / np.abs(b).max())

    d = diffdrr_time(*geom, poses, repeats)
    nd = nanodrr_time(*geom, poses, repeats)
    report = {
        "ref nearest-sampled(20000) vs exact": rel(near, exact),
        "diffdrr vs exact": rel(d["images"], exact),
        "diffdrr vs exact (vertically flipped, should be large)": rel(d["images"][:, ::-1], exact),
        "nanodrr vs trilinear-sampled(20000)": rel(nd["images"], tri),
        "nanodrr vs exact": rel(nd["images"], exact),
        "peak |DRR| (value x mm)": float(np.abs(exact).max()),
    }
    return report, d, nd


if __name__ == "__main__":
    report, d, nd = verify()
    for key, value in report.items():
        print(f"{key:58s} {value:.3e}")
    for res in (d, nd):
        print(f"{res['name']:20s} forward {res['forward_s'] * 1e3:8.2f} ms  "
              f"fwd+bwd {res['backward_s'] * 1e3:8.2f} ms")
