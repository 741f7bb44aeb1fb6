"""shellrt.torch: exact DRRs as a differentiable PyTorch operator (``pip install shellrt[torch]``).

The forward is the exact line integral of the volume along each ray (the 3D-DDA of the scalar
backend, in double). Its gradients are exact too, and taken in the same walk:

- with respect to the volume, the matched adjoint: the back projection of the upstream gradient,
  sum over rays of g_r x (length of ray r in voxel v);
- with respect to each ray (origin, direction, t_min, t_max), a sum over the plane crossings the
  walk makes, (value before - value after) x (how the crossing moves). Poses, source and detector
  positions reach it by autograd through the ray construction (:func:`detector_rays`).

The integral is not differentiable where a ray meets a voxel edge or corner or runs along a face
(a set of rays of measure zero); there the gradient is one of its one-sided values. The volume is
held in float32, as every backend holds it: the gradients are those of that float volume.

Where the walks run: a volume on the CPU is walked by the scalar backend in double; a volume on a
CUDA device by the same walks in float on the first OpenCL GPU (``opencl=`` names another OpenCL
device, a GPU or PoCL's CPU device, for any volume). The volume stays resident on that device
across calls; rays and results cross through host memory (CUDA and OpenCL share no buffers), and
the results come back to the rays' device. In float the integrals and the adjoint agree with the
double walks to float rounding, the ray derivatives too except for rays within float rounding of a
voxel edge (where the derivative jumps).

Label maps (segmentations) project too: :func:`project_labels` and :class:`LabelProjector` give
each ray's chord length in mm through each chosen label, exact, with derivatives with respect to
the rays and poses (a length moves where the ray enters or leaves its label: one term per label
boundary the ray crosses). They walk Shell over the label map's lossless BSP, whose regions are
large, on the host in double; with a CUDA label map or ``opencl=``, lengths without gradients
walk on the OpenCL device in float, and a call that needs gradients walks on the host.

Volumes are indexed ``[z, y, x]`` with ``spacing`` and ``origin`` in ``(x, y, z)`` order, mm, as
everywhere in shellrt. Rays are ``(..., 8)``: origin, direction (world mm), t_min, t_max; the
integral runs over t in [t_min, t_max] and is in value x mm.
"""

from __future__ import annotations

from typing import Optional, Sequence

import numpy as np
import torch

from . import _core, backproject, devices

__all__ = ["LabelProjector", "Projector", "back_project", "detector_rays", "project",
           "project_labels", "rigid_pose"]


def _triple(value, name: str) -> tuple:
    out = tuple(float(v) for v in value)
    if len(out) != 3:
        raise ValueError(f"{name} must have 3 numbers (x, y, z); got {len(out)}")
    return out


def _opencl_device(volume: torch.Tensor, opencl: Optional[str]) -> str:
    """The OpenCL device a volume's walks run on: "" for the host."""
    if opencl is not None:
        if not str(opencl):
            raise ValueError("opencl must name a device (an index or text of shellrt.devices())")
        return str(opencl)
    if volume.device.type != "cuda":
        return ""
    gpus = [d for d in devices() if d["gpu"]]
    if not gpus:
        raise RuntimeError("a volume on a CUDA device is walked on an OpenCL GPU, and OpenCL lists "
                           "none (shellrt.devices()); move the volume to the CPU or pass opencl=")
    return str(gpus[0]["index"])


def _operator(volume: torch.Tensor, spacing, origin, opencl=None) -> "_core._RayOperator":
    if volume.dim() != 3:
        raise ValueError(
            "the volume must be a 3-D tensor indexed [z, y, x] (or a 4-D batch of them); got "
            f"shape {tuple(volume.shape)}"
        )
    device = _opencl_device(volume, opencl)
    values = volume.detach().to("cpu", torch.float32).contiguous().numpy()
    return _core._RayOperator(values, _triple(spacing, "spacing"), _triple(origin, "origin"),
                              device)


def _flat_rays(rays: torch.Tensor) -> np.ndarray:
    if rays.shape[-1] != 8:
        raise ValueError(
            "rays must have 8 numbers each (origin, direction, t_min, t_max); got shape "
            f"{tuple(rays.shape)}"
        )
    return rays.detach().to("cpu", torch.float64).reshape(-1, 8).contiguous().numpy()


class _Integrals(torch.autograd.Function):
    """Path integrals of a volume along rays; backward: the adjoint and the ray derivatives."""

    @staticmethod
    def forward(ctx, volume, rays, operator):
        flat = _flat_rays(rays)
        values, derivatives = operator.trace(flat, ctx.needs_input_grad[1])
        ctx.operator = operator
        ctx.flat = flat
        ctx.derivatives = derivatives
        ctx.volume_meta = (volume.dtype, volume.device)
        out_dtype = torch.promote_types(volume.dtype, rays.dtype)
        return torch.from_numpy(values).reshape(rays.shape[:-1]).to(rays.device, out_dtype)

    @staticmethod
    def backward(ctx, grad):
        grad_volume = grad_rays = None
        g = grad.detach().to("cpu", torch.float64).reshape(-1).contiguous()
        if ctx.needs_input_grad[0]:
            dtype, device = ctx.volume_meta
            adjoint = ctx.operator.back_project(ctx.flat, g.numpy())
            grad_volume = torch.from_numpy(adjoint).to(device, dtype)
        if ctx.needs_input_grad[1]:
            d = torch.from_numpy(ctx.derivatives) * g[:, None]
            grad_rays = d.reshape(grad.shape + (8,)).to(grad.device, grad.dtype)
        return grad_volume, grad_rays, None


def project(volume: torch.Tensor, rays: torch.Tensor, spacing, origin=(0.0, 0.0, 0.0), *,
            opencl: Optional[str] = None):
    """The exact line integral of ``volume`` along each ray, shape ``rays.shape[:-1]``.

    ``volume`` is (D, H, W), or a batch (B, D, H, W) whose volume b the rays ``rays[b]`` cross
    (one grid: the same spacing and origin). Differentiable with respect to the volume (the
    matched adjoint) and the rays. The volume's 3D-DDA is built on each call; :class:`Projector`
    keeps it for a volume that does not change. ``opencl`` names the OpenCL device to walk on
    (module docstring).
    """
    if volume.dim() == 4:
        if rays.dim() < 2 or rays.shape[0] != volume.shape[0]:
            raise ValueError(f"a batch of {volume.shape[0]} volumes needs rays of shape "
                             f"({volume.shape[0]}, ..., 8); got {tuple(rays.shape)}")
        return torch.stack([project(v, r, spacing, origin, opencl=opencl)
                            for v, r in zip(volume, rays)])
    return _Integrals.apply(volume, rays, _operator(volume, spacing, origin, opencl))


def _label_operator(labels: torch.Tensor, spacing, origin, label_values,
                    opencl=None) -> "_core._LabelOperator":
    if labels.dim() != 3:
        raise ValueError(
            f"the label map must be a 3-D tensor indexed [z, y, x]; got shape {tuple(labels.shape)}"
        )
    if labels.is_floating_point() or labels.is_complex() or labels.dtype == torch.bool:
        raise TypeError(f"a label map holds integers; this one holds {labels.dtype}")
    device = _opencl_device(labels, opencl)
    values = labels.detach().to("cpu").contiguous().numpy()
    chosen = [int(v) for v in (label_values or [])]
    return _core._LabelOperator(values, _triple(spacing, "spacing"), _triple(origin, "origin"),
                                chosen, device)


class _LabelLengths(torch.autograd.Function):
    """Per-label chord lengths along rays; backward: their derivatives with respect to the rays."""

    @staticmethod
    def forward(ctx, rays, operator):
        flat = _flat_rays(rays)
        lengths, derivatives = operator.trace(flat, ctx.needs_input_grad[0])
        ctx.derivatives = derivatives
        channels = len(operator.labels)
        dtype = rays.dtype if rays.is_floating_point() else torch.float32
        return torch.from_numpy(lengths).reshape(rays.shape[:-1] + (channels,)).to(rays.device,
                                                                                  dtype)

    @staticmethod
    def backward(ctx, grad):
        channels = grad.shape[-1]
        g = grad.detach().to("cpu", torch.float64).reshape(-1, channels, 1)
        d = (torch.from_numpy(ctx.derivatives) * g).sum(1)
        return d.reshape(grad.shape[:-1] + (8,)).to(grad.device, grad.dtype), None


def project_labels(labels: torch.Tensor, rays: torch.Tensor, spacing, origin=(0.0, 0.0, 0.0), *,
                   label_values: Optional[Sequence[int]] = None,
                   opencl: Optional[str] = None) -> torch.Tensor:
    """Each ray's chord length in mm through each label of ``labels``, shape
    ``rays.shape[:-1] + (C,)``: channel c is ``label_values[c]`` (default: every label present,
    ascending). ``labels`` is an integer tensor (D, H, W); the lengths are exact and
    differentiable with respect to the rays. The label map's Shell is built on each call;
    :class:`LabelProjector` keeps it."""
    return _LabelLengths.apply(rays, _label_operator(labels, spacing, origin, label_values,
                                                     opencl))


def back_project(rays: torch.Tensor, weights: torch.Tensor, shape: Sequence[int], spacing,
                 origin=(0.0, 0.0, 0.0)) -> torch.Tensor:
    """The adjoint of :func:`project` for a volume of ``shape`` (z, y, x)
    (:func:`shellrt.backproject`), float64 on the weights' device."""
    out = backproject(_flat_rays(rays), weights.detach().to("cpu", torch.float64).numpy(), shape,
                      _triple(spacing, "spacing"), _triple(origin, "origin"))
    return torch.from_numpy(out).to(weights.device)


def rigid_pose(rotation: torch.Tensor, translation: torch.Tensor) -> torch.Tensor:
    """(B, 4, 4) rigid transforms from axis-angle rotations (B, 3), radians, and translations
    (B, 3), mm; differentiable in both (Rodrigues' formula, with its series near 0)."""
    rotation = torch.as_tensor(rotation)
    translation = torch.as_tensor(translation, dtype=rotation.dtype)
    if rotation.dim() == 1:
        rotation = rotation[None]
    if translation.dim() == 1:
        translation = translation[None]
    theta2 = (rotation * rotation).sum(-1, keepdim=True)[..., None]
    small = theta2 < 1e-12
    theta2_safe = torch.where(small, torch.ones_like(theta2), theta2)
    theta = theta2_safe.sqrt()
    a = torch.where(small, 1 - theta2 / 6, torch.sin(theta) / theta)
    b = torch.where(small, 0.5 - theta2 / 24, (1 - torch.cos(theta)) / theta2_safe)
    x, y, z = rotation.unbind(-1)
    zero = torch.zeros_like(x)
    k = torch.stack([zero, -z, y, z, zero, -x, -y, x, zero], -1).reshape(-1, 3, 3)
    eye = torch.eye(3, dtype=rotation.dtype, device=rotation.device).expand_as(k)
    r = eye + a * k + b * (k @ k)
    top = torch.cat([r, translation[..., None]], -1)
    bottom = torch.tensor([0.0, 0.0, 0.0, 1.0], dtype=rotation.dtype, device=rotation.device)
    return torch.cat([top, bottom.expand(top.shape[0], 1, 4)], -2)


def detector_rays(pose: torch.Tensor, sdd, rows: int, cols: int, delx, dely=None, x0=0.0,
                  y0=0.0) -> torch.Tensor:
    """Rays (B, rows, cols, 8) from an X-ray source to the centres of a flat detector's pixels.

    ``pose`` (B, 4, 4) maps the camera frame to the world (mm). In the camera frame the source is
    at the origin and the detector is the plane z = ``sdd``, its pixel (r, c) centred at
    x = (c - (cols - 1) / 2) * delx + x0, y = (r - (rows - 1) / 2) * dely + y0. Each ray runs from
    the source (t = 0) to its pixel (t = 1). Differentiable in the pose, and in ``sdd``,
    ``delx``, ``dely``, ``x0`` and ``y0`` where they are given as tensors.
    """
    pose = torch.as_tensor(pose)
    if pose.dim() == 2:
        pose = pose[None]
    if pose.shape[-2:] != (4, 4):
        raise ValueError(f"pose must be (B, 4, 4); got {tuple(pose.shape)}")
    if rows < 1 or cols < 1:
        raise ValueError(f"the detector needs at least one pixel; got {rows} x {cols}")
    dely = delx if dely is None else dely
    opts = dict(dtype=pose.dtype, device=pose.device)
    u = (torch.arange(cols, **opts) - (cols - 1) / 2) * delx + x0
    v = (torch.arange(rows, **opts) - (rows - 1) / 2) * dely + y0
    vv, uu = torch.meshgrid(v, u, indexing="ij")
    pixels = torch.stack([uu, vv, torch.zeros_like(uu) + sdd], -1)  # (rows, cols, 3)
    r = pose[:, :3, :3]
    t = pose[:, :3, 3]
    direction = torch.einsum("bij,rcj->brci", r, pixels)
    source = t[:, None, None, :].expand_as(direction)
    bounds = torch.tensor([0.0, 1.0], **opts).expand(direction.shape[:-1] + (2,))
    return torch.cat([source, direction, bounds], -1)


class _DetectorModule(torch.nn.Module):
    """A flat detector's geometry (:func:`detector_rays`), kept for a module's poses."""

    def __init__(self, sdd, rows, cols, delx, dely, x0, y0):
        super().__init__()
        self.sdd, self.rows, self.cols = float(sdd), int(rows), int(cols or rows)
        self.delx, self.dely, self.x0, self.y0 = float(delx), dely, float(x0), float(y0)

    def _rays(self, pose: torch.Tensor) -> torch.Tensor:
        return detector_rays(pose, self.sdd, self.rows, self.cols, self.delx, self.dely, self.x0,
                             self.y0)


class Projector(_DetectorModule):
    """DRRs of a fixed volume at camera poses, differentiable in the poses.

    ``Projector(volume, spacing, origin, sdd=..., rows=..., cols=..., delx=...)(pose)`` gives
    (B, 1, rows, cols) line integrals in value x mm; ``pose`` is (B, 4, 4) as in
    :func:`detector_rays`. The volume's 3D-DDA is built once, here, on the volume's device or
    the OpenCL device ``opencl`` names (module docstring). For gradients with respect to the
    volume too, call :func:`project` with :func:`detector_rays`.
    """

    def __init__(self, volume, spacing, origin=(0.0, 0.0, 0.0), *, sdd: float, rows: int,
                 cols: Optional[int] = None, delx: float, dely: Optional[float] = None,
                 x0: float = 0.0, y0: float = 0.0, opencl: Optional[str] = None):
        super().__init__(sdd, rows, cols, delx, dely, x0, y0)
        volume = torch.as_tensor(volume)
        self._operator = _operator(volume, spacing, origin, opencl)
        # The operator holds the volume; autograd needs only a tensor in its place, of no size.
        self.register_buffer("_volume", torch.empty(0, dtype=torch.float32), persistent=False)

    def forward(self, pose: torch.Tensor) -> torch.Tensor:
        images = _Integrals.apply(self._volume, self._rays(pose), self._operator)
        return images[:, None]

    @property
    def device(self) -> Optional[str]:
        """The OpenCL device the walks run on, or None where they run on the host."""
        return self._operator.device

    def last_timing(self) -> Optional[dict]:
        """The device seconds of the last walk's uploads, kernels and downloads (None on the
        host)."""
        return self._operator.last_timing()


class LabelProjector(_DetectorModule):
    """Projected masks of a fixed label map at camera poses, differentiable in the poses.

    ``LabelProjector(labels, spacing, origin, sdd=..., rows=..., cols=..., delx=...)(pose)`` gives
    (B, C, rows, cols) chord lengths in mm, channel c through label ``label_values[c]`` (default:
    every label present, ascending; :attr:`label_values` lists them); ``pose`` is (B, 4, 4) as in
    :func:`detector_rays`. The label map's Shell (over its lossless BSP) is built once, here.
    """

    def __init__(self, labels, spacing, origin=(0.0, 0.0, 0.0), *, sdd: float, rows: int,
                 cols: Optional[int] = None, delx: float, dely: Optional[float] = None,
                 x0: float = 0.0, y0: float = 0.0, label_values: Optional[Sequence[int]] = None,
                 opencl: Optional[str] = None):
        super().__init__(sdd, rows, cols, delx, dely, x0, y0)
        self._operator = _label_operator(torch.as_tensor(labels), spacing, origin, label_values,
                                         opencl)

    def forward(self, pose: torch.Tensor) -> torch.Tensor:
        return _LabelLengths.apply(self._rays(pose), self._operator).permute(0, 3, 1, 2)

    @property
    def label_values(self) -> list:
        """The labels of the channels, in channel order."""
        return list(self._operator.labels)

    @property
    def regions(self) -> int:
        """The regions of the label map's Shell (its lossless BSP)."""
        return self._operator.regions

    @property
    def device(self) -> Optional[str]:
        """The OpenCL device lengths without gradients walk on, or None for the host."""
        return self._operator.device
