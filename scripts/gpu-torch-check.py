#!/usr/bin/env python3
"""Times shellrt.torch's Projector on a CUDA volume: scripts/gpu-bench's torch stage.

usage: scripts/gpu-torch-check.py [CT.mha] [--size N] [--views N] [--repeat N] [--warmup N]
                                  [--md PATH] [--device cpu --opencl DEVICE]

The volume: the CT (a MetaImage, read here with numpy, since the module may be built without
ITK) in attenuation (mu = max(0, (HU + 1000) / 1000) x shellrt.MU_WATER), moved to the GPU as
float32 and resampled there (trilinear) to 512 x 512 x 128 voxels (x, y, z); without a CT, the
thorax phantom at that size. The views: --views poses about the volume's centre, the source
600 mm from it and the detector --size^2 pixels 1000 mm from the source.

Per --size^2 view, median of --repeat calls after --warmup, cycling through the views:

  forward             Projector(pose) for a pose that needs no gradient: the integrals kernel
  forward + backward  the same with the pose's gradient of sum(weight x pixel): the gradients
                      kernel in the forward, the chain rule through the rays in PyTorch

each timed end to end (torch.cuda.synchronize() then the wall clock: the rays made on the GPU,
copied to the host, walked on the OpenCL device, the results copied back to the GPU), beside
the device seconds of the walk that Projector.last_timing() reports (OpenCL profiling events:
rays up, kernel, results down). The rest of the wall time is staging on the host. Then the
GPU's images and pose gradients against the host's double walks on small views. (--device cpu
with --opencl naming an OpenCL device, PoCL's say, runs the same on a machine without CUDA.)
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch

import shellrt
from shellrt.torch import Projector, _flat_rays, detector_rays, rigid_pose

SHAPE = (128, 512, 512)  # (z, y, x)
METATYPES = {"MET_SHORT": "<i2", "MET_USHORT": "<u2", "MET_CHAR": "i1", "MET_UCHAR": "u1",
             "MET_INT": "<i4", "MET_FLOAT": "<f4", "MET_DOUBLE": "<f8"}


def read_metaimage(path: Path):
    """(array [z, y, x], spacing (x, y, z), origin (x, y, z)) of an uncompressed MetaImage with
    its voxels in the same file and an identity orientation."""
    data = path.read_bytes()
    header, offset = {}, 0
    while True:
        end = data.index(b"\n", offset)
        key, _, value = data[offset:end].decode().partition("=")
        header[key.strip()] = value.strip()
        offset = end + 1
        if key.strip() == "ElementDataFile":
            break
    if header.get("ElementDataFile") != "LOCAL" or header.get("CompressedData", "False") == "True":
        raise SystemExit(f"{path}: only uncompressed MetaImages with LOCAL data are read here")
    if header.get("TransformMatrix", "1 0 0 0 1 0 0 0 1").split() != "1 0 0 0 1 0 0 0 1".split():
        raise SystemExit(f"{path}: only an identity TransformMatrix is read here")
    dims = [int(v) for v in header["DimSize"].split()]
    dtype = np.dtype(METATYPES[header["ElementType"]])
    if header.get("BinaryDataByteOrderMSB", "False") == "True":
        dtype = dtype.newbyteorder(">")
    count = dims[0] * dims[1] * dims[2]
    array = np.frombuffer(data, dtype, count, offset).reshape(dims[2], dims[1], dims[0])
    spacing = tuple(float(v) for v in header["ElementSpacing"].split())
    origin = tuple(float(v) for v in header.get("Offset", "0 0 0").split())
    return array, spacing, origin


def gpu_volume(ct: str | None, device: str):
    """The volume in mu on the GPU, (z, y, x) = SHAPE, with its spacing and origin, and what it
    is."""
    if ct:
        hu, spacing, origin = read_metaimage(Path(ct))
        what = f"{Path(ct).name} ({hu.shape[2]}x{hu.shape[1]}x{hu.shape[0]} {hu.dtype})"
    else:
        spacing = (500.0 / SHAPE[2], 500.0 / SHAPE[1], 320.0 / SHAPE[0])
        phantom = shellrt.phantom(shape=SHAPE, spacing=spacing)
        hu, origin = phantom.array, phantom.origin
        what = "the thorax phantom (synthetic)"
    t = torch.from_numpy(hu.astype(np.float32)).to(device)
    mu = ((t + 1000) / 1000).clamp_(min=0) * shellrt.MU_WATER
    if tuple(mu.shape) != SHAPE:
        # Voxel centres at the ends stay where they were (align_corners): the extent is kept.
        old = mu.shape
        mu = torch.nn.functional.interpolate(mu[None, None], size=SHAPE, mode="trilinear",
                                             align_corners=True)[0, 0]
        spacing = tuple(spacing[a] * (old[2 - a] - 1) / (SHAPE[2 - a] - 1) for a in range(3))
        what += ", trilinear to 512x512x128"
    return mu.contiguous(), spacing, origin, what


def poses(volume_shape, spacing, origin, views: int, device: str) -> torch.Tensor:
    """(views, 4, 4) on the GPU: the camera's z axis horizontal through the centre, turned by
    10 + 180 v / views degrees about the world's z axis; the source 600 mm from the centre. The
    centre is moved off the voxel faces (an even grid's middle is one), and no view is along an
    axis: rays along a face are where the integral has no derivative (shellrt.torch)."""
    z, y, x = volume_shape
    off = (0.37, 0.29, 0.31)
    centre = torch.tensor([origin[a] + spacing[a] * ((n - 1) / 2 + off[a])
                           for a, n in enumerate((x, y, z))], dtype=torch.float64)
    zero = torch.zeros(3, dtype=torch.float64)
    back = rigid_pose(zero, torch.tensor([0.0, 0.0, -600.0], dtype=torch.float64))[0]
    tilt = rigid_pose(torch.tensor([math.pi / 2, 0.0, 0.0], dtype=torch.float64), zero)[0]
    to_centre = rigid_pose(zero, centre)[0]
    out = []
    for v in range(views):
        angle = math.radians(10.0 + 180.0 * v / views)
        spin = rigid_pose(torch.tensor([0.0, 0.0, angle], dtype=torch.float64), zero)[0]
        out.append(to_centre @ spin @ tilt @ back)
    return torch.stack(out).to(device)


def synchronize():
    if torch.cuda.is_available():
        torch.cuda.synchronize()


def timed(call, repeat: int, warmup: int):
    """Median wall ms of call(i) (each ended by torch.cuda.synchronize()) and the median of each
    of the device seconds in ms that it returns (last_timing()'s dict), if it returns them."""
    walls, device = [], {}
    for i in range(warmup + repeat):
        synchronize()
        start = time.perf_counter()
        timing = call(i)
        timing = timing if isinstance(timing, dict) else None
        synchronize()
        wall = time.perf_counter() - start
        if i < warmup:
            continue
        walls.append(wall * 1e3)
        for k, v in (timing or {}).items():
            device.setdefault(k, []).append(v * 1e3)
    return statistics.median(walls), {k: statistics.median(v) for k, v in device.items()}


def breakdown(projector, pose, geometry, n: int, repeat: int, warmup: int):
    """The steps of a Projector call (shellrt/torch.py), each timed alone: (name, median ms)."""
    operator = projector._operator
    made = [detector_rays(p[None], geometry["sdd"], n, n, geometry["delx"]) for p in pose]
    flat = _flat_rays(made[0])
    values, derivatives = operator.trace(flat, True)
    device = made[0].device
    grad = torch.rand(n * n, dtype=torch.float64).to(device)
    pinned = torch.empty(made[0].shape, dtype=torch.float64,
                         pin_memory=device.type == "cuda")

    def pinned_copy(i):
        pinned.copy_(made[i % len(made)])

    def chain(i):
        g = grad.detach().to("cpu", torch.float64).reshape(-1).contiguous()
        (torch.from_numpy(derivatives) * g[:, None]).reshape(1, n, n, 8).to(device)

    mib = n * n / 2**20
    steps = [
        ("rays made on the GPU (detector_rays, float64)",
         lambda i: detector_rays(pose[i % len(pose)][None], geometry["sdd"], n, n,
                                 geometry["delx"])),
        (f"rays to the host (_flat_rays: .to('cpu', float64), {64 * mib:.0f} MiB, pageable)",
         lambda i: _flat_rays(made[i % len(made)])),
        ("the same copy into a pinned buffer allocated once (for scale)", pinned_copy),
        ("operator.trace, integrals (C++: rays to float, upload, kernel, download)",
         lambda i: operator.trace(flat, False)),
        ("operator.trace, integrals and ray derivatives",
         lambda i: operator.trace(flat, True)),
        (f"integrals back to the GPU ({8 * mib:.0f} MiB)",
         lambda i: torch.from_numpy(values).reshape(1, n, n).to(device)),
        (f"backward: upstream gradient to the host, derivatives x it there, to the GPU "
         f"({64 * mib:.0f} MiB)",
         chain),
    ]
    return [(name, timed(call, repeat, warmup)[0]) for name, call in steps]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("ct", nargs="?", help="a MetaImage CT (default: the thorax phantom)")
    parser.add_argument("--size", type=int, default=1024, help="detector pixels a side")
    parser.add_argument("--views", type=int, default=4)
    parser.add_argument("--repeat", type=int, default=10)
    parser.add_argument("--warmup", type=int, default=3)
    parser.add_argument("--md", help="also write the report here (markdown)")
    parser.add_argument("--device", default="cuda", help="the volume's torch device")
    parser.add_argument("--opencl", help="the OpenCL device (default: the first GPU for CUDA)")
    args = parser.parse_args()
    if args.device == "cuda" and not torch.cuda.is_available():
        print("no CUDA device", file=sys.stderr)
        return 1
    lines = []

    def say(text=""):
        print(text, flush=True)
        lines.append(text)

    mu, spacing, origin, what = gpu_volume(args.ct, args.device)
    pose = poses(mu.shape, spacing, origin, args.views, args.device)
    n = args.size
    geometry = dict(sdd=1000.0, rows=n, cols=n, delx=0.85 * 1024 / n)
    synchronize()
    start = time.perf_counter()
    projector = Projector(mu, spacing, origin, opencl=args.opencl, **geometry)
    build_s = time.perf_counter() - start
    card = torch.cuda.get_device_name() if args.device == "cuda" else args.device
    say(f"device: {card}; torch {torch.__version__}; OpenCL {projector.device}")
    say(f"volume: {what}, on {mu.device}, float32, spacing "
        f"({spacing[0]:.4g}, {spacing[1]:.4g}, {spacing[2]:.4g}) mm")
    say(f"Projector(volume on {mu.device}): {build_s:.2f} s (to the host, its 3D-DDA built "
        "there, uploaded to the OpenCL device; the first also opens the device and builds its "
        "programs)")
    weight = torch.rand((1, 1, n, n), dtype=torch.float64,
                        generator=torch.Generator().manual_seed(1)).to(args.device)

    def forward(i):
        projector(pose[i % len(pose)][None])
        return projector.last_timing()

    def forward_backward(i):
        p = pose[i % len(pose)][None].clone().requires_grad_()
        (projector(p) * weight).sum().backward()
        assert p.grad is not None and p.grad.device == p.device
        return projector.last_timing()

    rows = []
    for name, call in (("forward", forward), ("forward + backward", forward_backward)):
        wall, device = timed(call, args.repeat, args.warmup)
        walk = sum(device.values())
        rows.append((name, wall, device["upload_s"], device["kernel_s"], device["download_s"],
                     wall - walk, device["kernel_s"] / wall))

    say()
    say(f"Projector per {n}^2 view ({n * n} rays), median of {args.repeat} after {args.warmup} "
        f"warm-up, {args.views} views in turn")
    say()
    say("| call | wall ms | rays up ms | kernel ms | results down ms | host staging ms "
        "(wall - device) | kernel share of wall |")
    say("|---|---|---|---|---|---|---|")
    for name, wall, up, kernel, down, staging, share in rows:
        say(f"| {name} | {wall:.2f} | {up:.2f} | {kernel:.2f} | {down:.2f} | {staging:.2f} | "
            f"{100 * share:.1f}% |")
    say()
    say(f"where a view's wall time goes: shellrt.torch's steps one by one (median ms of "
        f"{args.repeat})")
    say()
    say("| step | ms |")
    say("|---|---|")
    for step, ms in breakdown(projector, pose, geometry, n, args.repeat, args.warmup):
        say(f"| {step} | {ms:.2f} |")

    # The GPU's walks in float against the host's in double, on a small view.
    small = dict(geometry, rows=64, cols=64, delx=0.85 * 1024 / 64)
    host = Projector(mu.cpu(), spacing, origin, **small)
    gpu = Projector(mu, spacing, origin, opencl=args.opencl, **small)
    worst_image = worst_gradient = worst_norm = 0.0
    for v in range(len(pose)):
        images, gradients = [], []
        for projector_, device in ((host, "cpu"), (gpu, args.device)):
            p = pose[v][None].to(device).clone().requires_grad_()
            drr = projector_(p)
            drr.square().sum().backward()
            images.append(drr.detach().cpu())
            gradients.append(p.grad.cpu())
        worst_image = max(worst_image, float((images[1] - images[0]).abs().max() /
                                             images[0].abs().max()))
        off = gradients[1] - gradients[0]
        worst_gradient = max(worst_gradient, float(off.abs().max() / gradients[0].abs().max()))
        worst_norm = max(worst_norm, float(off.norm() / gradients[0].norm()))
    say(f"{args.device} volume on OpenCL (float) against the host (double), {len(pose)} 64^2 "
        f"views: images within {worst_image:.1e} of their maximum; pose gradients of "
        f"sum(pixel^2) within {worst_gradient:.1e} of their largest entry, "
        f"{worst_norm:.1e} of their norm")
    if args.md:
        Path(args.md).write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
