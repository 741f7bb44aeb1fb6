"""shellrt: DRRs, path integrals and region lists of CT volumes through the Shell structure.

The Python side of the `shell` library and its CLI (`shellrt`): the same headers, the same
checks, the same images. Volumes are numpy arrays indexed ``[z, y, x]`` with ``spacing`` and
``origin`` in ``(x, y, z)`` order, as SimpleITK's ``GetArrayFromImage``, ``GetSpacing`` and
``GetOrigin`` give them. See docs/python.md.

Errors: ``ValueError`` for a bad argument or geometry, :class:`InputError` (an ``OSError``) for a
missing, unreadable or corrupt file, :class:`OutputError` (an ``OSError``) for a file that
cannot be written (an existing one without ``overwrite=True``), ``RuntimeError`` for a tolerance the run could not keep or
an OpenCL failure. Each carries the one-line message shellrt prints.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib.metadata import version as _version
from typing import Optional, Sequence, Union

import numpy as np

from ._core import InputError, OutputError, Scene, Volume, devices, phantom, read_volume
from . import _core

__all__ = [
    "DRRResult",
    "InputError",
    "MU_WATER",
    "OutputError",
    "backproject",
    "Projector",
    "Scene",
    "Volume",
    "backends",
    "devices",
    "drr",
    "label_drr",
    "phantom",
    "read_volume",
    "render",
    "trace",
]

__version__ = _version("shellrt")
"""The package's version: the project's, from the installed package's metadata."""


def __dir__() -> list:
    # The package's own names only, not those it imports (Optional, np, annotations, ...).
    return sorted(__all__ + ["__version__"])

MU_WATER = 0.0195
"""Linear attenuation of water per mm at about 70 keV: hu_conversion's default mu_water."""


@dataclass
class DRRResult:
    """The images of a drr call and what the run chose and measured."""

    images: np.ndarray
    """float32, (views, rows, cols); row 0 lies on the vup side. Path integrals in value x mm
    (exp(-integral) with exponential=True)."""
    structure: str
    """What traced: 'dda' (exact 3D-DDA), 'shell' or 'kdrope'."""
    plan: str
    """Why: the planner's reason, or 'asked for', or "the scene's Shell"."""
    explain: list = field(default_factory=list)
    """The planner's estimates, one line each (shellrt drr --explain)."""
    tolerance: float = 0.0
    measured: bool = False
    """Whether the error was measured: a lossy structure, against exact rays."""
    error_worst: Optional[float] = None
    """Worst relative error over the sampled body rays; None where nothing was measured (an
    exact structure)."""
    error_mean: Optional[float] = None
    body_rays: Optional[int] = None
    """Random body rays the error is measured on; None where nothing was measured."""
    tolerance_check: str = "certified"
    """How a tolerance is kept: 'certified' (every body pixel, by construction) or 'sampled'."""
    certified_bound: Optional[float] = None
    """A certified lossy image: the largest certified relative bound of a pixel kept (every body
    pixel within the tolerance); None where no bound was traced."""
    retraced: Optional[int] = None
    """A certified lossy image: pixels whose bound did not prove the tolerance, traced again
    exactly; of retrace_candidates, the pixels that may be body pixels."""
    retrace_candidates: Optional[int] = None
    retrace_s: Optional[float] = None
    regions: int = 0
    """Regions of the partition traced (voxels for the DDA)."""
    build_s: float = 0.0
    trace_s: float = 0.0
    note: str = ""
    """What was recognised in the input (HU converted), as shellrt prints it."""
    labels: Optional[list] = None
    """label_drr: the label of each channel of images (views, labels, rows, cols)."""

    def __array__(self, dtype=None, copy=None):
        return self.images if dtype is None else self.images.astype(dtype)

    def __repr__(self) -> str:
        # The images as their shape: printing a result must not print every pixel.
        images = f"<{self.images.dtype} {self.images.shape}>"
        fields = [f"images={images}", f"structure={self.structure!r}", f"plan={self.plan!r}",
                  f"measured={self.measured}"]
        if self.measured:
            fields += [f"error_worst={self.error_worst:.3g}", f"error_mean={self.error_mean:.3g}",
                       f"body_rays={self.body_rays}"]
        if self.certified_bound is not None:
            fields += [f"certified_bound={self.certified_bound:.3g}",
                       f"retraced={self.retraced}"]
        if self.labels is not None:
            fields += [f"labels={self.labels}"]
        fields += [f"regions={self.regions}", f"build_s={self.build_s:.3g}",
                   f"trace_s={self.trace_s:.3g}"]
        return f"DRRResult({', '.join(fields)})"


def label_drr(
    labels: Volume,
    *,
    label_values: Optional[Sequence[int]] = None,
    density: Optional[Volume] = None,
    hu_conversion: str = "auto",
    mu_water: float = MU_WATER,
    structure: str = "auto",
    backend: str = "simd",
    device: str = "",
    max_memory: int = 0,
    **views,
) -> DRRResult:
    """Projected masks of a label map (a segmentation), as shellrt drr --labels makes them: for
    each view and label, every ray's chord length in mm through the voxels of that label, exact.

    labels: a Volume of integer labels (0 to 2^24 - 1). label_values: the labels to project, one
    channel each (default every label present, ascending); a label the map does not hold raises
    ValueError. The geometry keywords are drr's (sad, sid, resolution, size, normal, vup, center,
    isocenter, angles, start_angle, angle_step). structure 'auto' lets the planner choose between
    the exact 3D-DDA and a Shell over the label map's lossless BSP (few, large regions: a
    segmentation is the case Shell is built for); 'shell', 'kdrope' and 'dda' force one. Every
    structure gives the same lengths (Shell's equal the DDA's bit for bit on the CPU).

    density: a Volume on the labels' grid (a CT and its segmentation) makes per-label DRRs
    instead: each ray's line integral of the density through each label's voxels, exact (the
    channels of every label sum to drr's image). Its values are converted as drr converts them
    (hu_conversion, mu_water); structure applies to the label map's walk and the density's alike.
    A grid that differs from the labels' raises ValueError naming both.

    Returns a DRRResult whose images are (views, labels, rows, cols) float32 and whose labels
    list each channel's label.
    """
    geometry = {**_GEOMETRY, **_views(views)}
    request = _request(**geometry, tolerance=0.0, structure=structure,
                       hu_conversion=hu_conversion, mu_water=mu_water, backend=backend,
                       device=device, max_memory=max_memory, samples_per_view=16384)
    if not isinstance(labels, Volume):
        raise TypeError("label_drr takes a shellrt.Volume of labels "
                        "(shellrt.Volume(array, spacing, origin) wraps a numpy array)")
    if density is not None and not isinstance(density, Volume):
        raise TypeError("label_drr's density is a shellrt.Volume on the labels' grid")
    asked = [] if label_values is None else [int(v) for v in label_values]
    return DRRResult(**_core._drr_labels(labels, request, asked, density))


def backends() -> list:
    """The backends this machine can trace on: 'scalar', 'simd', and 'opencl' where a device
    exists."""
    return ["scalar", "simd"] + (["opencl"] if devices() else [])


def _pair(value, name: str) -> tuple:
    values = tuple(float(v) for v in np.ravel(value))
    if len(values) == 1:
        values = values * 2
    if len(values) != 2:
        raise ValueError(f"{name} takes one or two numbers")
    return values


def _request(sad, sid, resolution, size, normal, vup, center, isocenter, angles, start_angle,
             angle_step, tolerance, structure, hu_conversion, mu_water, backend, device,
             max_memory, samples_per_view, tolerance_check="certified", seed=1):
    w, h = (int(v) for v in _pair(resolution, "resolution"))
    return _core._drr_request(
        float(sad), float(sid), tuple(normal), tuple(vup), (w, h), _pair(size, "size"),
        None if center is None else _pair(center, "center"),
        None if isocenter is None else tuple(isocenter), int(angles), float(start_angle),
        None if angle_step is None else float(angle_step), float(tolerance), structure,
        hu_conversion, float(mu_water), backend, device, int(max_memory), int(samples_per_view),
        tolerance_check, int(seed))


def drr(
    source: Union[Volume, Scene],
    *,
    sad: float = 1000.0,
    sid: float = 1500.0,
    resolution: Union[int, Sequence[int]] = (512, 512),
    size: Union[float, Sequence[float]] = (400.0, 400.0),
    normal: Sequence[float] = (0.0, -1.0, 0.0),
    vup: Sequence[float] = (0.0, 0.0, 1.0),
    center: Optional[Sequence[float]] = None,
    isocenter: Optional[Sequence[float]] = None,
    angles: int = 1,
    start_angle: float = 0.0,
    angle_step: Optional[float] = None,
    tolerance: float = 0.0,
    structure: str = "auto",
    hu_conversion: str = "auto",
    mu_water: float = MU_WATER,
    exponential: bool = False,
    backend: str = "simd",
    device: str = "",
    max_memory: int = 0,
    samples_per_view: int = 16384,
    tolerance_check: str = "certified",
    seed: int = 1,
) -> DRRResult:
    """Cone-beam DRRs of a volume or a scene, with plastimatch's geometry (shellrt drr).

    sad, sid: source to isocenter and to detector, mm (sid > sad). resolution: (W, H) pixels.
    size: detector (width, height) mm. normal: isocenter -> source direction; vup: detector up.
    center: (c, r) pixel of the detector centre (default the middle). isocenter: (x, y, z) mm
    (default the volume's centre). angles views rotate the normal about vup from start_angle,
    every angle_step degrees (default 360 / angles).

    A Volume runs the job shellrt drr runs (shell::pipeline): tolerance E (relative, on body
    rays; 0 exact) and structure 'auto' (the planner's choice), 'shell', 'kdrope' (over the
    lossless BSP, or the partition a tolerance calibrates) or 'dda'. tolerance_check 'certified'
    keeps E on every body pixel by construction (a certified bound per pixel, exact retrace of
    each pixel it does not prove: certified_bound, retraced); 'sampled' checks it on random exact
    rays drawn from seed and raises RuntimeError where one of them is beyond E. A Scene is
    traced through its own Shell ('shell', or 'kdrope' or 'dda' over its regions). Either is traced on backend
    'simd' (float packets of rays on every core, the default), 'scalar' (double, the reference)
    or 'opencl' (device: an index or text of devices()).

    hu_conversion 'auto' converts a volume in HU (signed, minimum about -1000) to attenuation
    mu = mu_water (1 + HU/1000); 'linear' forces it, 'none' integrates the values as they are.
    exponential=True returns exp(-integral). The GIL is released while tracing.
    """
    request = _request(sad, sid, resolution, size, normal, vup, center, isocenter, angles,
                       start_angle, angle_step, tolerance, structure, hu_conversion, mu_water,
                       backend, device, max_memory, samples_per_view, tolerance_check, seed)
    if isinstance(source, Scene):
        out = _core._drr_scene(source, request, bool(exponential))
    elif isinstance(source, Volume):
        out = _core._drr_volume(source, request, bool(exponential))
    else:
        raise TypeError("drr takes a shellrt.Volume or a shellrt.Scene "
                        "(shellrt.Volume(array, spacing, origin) wraps a numpy array)")
    return DRRResult(**out)


class Projector:
    """A volume planned and built once, then traced for many poses: a registration loop's DRRs.

    ``drr(volume, ...)`` plans and builds on every call; a Projector does it once, on planning
    views (the geometry keywords of :func:`drr`: by default 8 views of 512x512 about the
    volume's centre), weighing the build against ``expected_drrs`` images of that size. Then
    ``projector.drr(...)`` traces any views through what it built: the same geometry keywords,
    each defaulting to the planning geometry's (one view, at start_angle 0).
    With a tolerance, each call's images are certified on every body pixel (tolerance_check
    'certified') or measured on random exact rays of their own and refused (RuntimeError) beyond
    it ('sampled'), as drr's are. The images are traced on
    ``backend`` ('simd', 'scalar' or 'opencl', with ``device``), as drr's.
    """

    def __init__(self, volume: Volume, *, tolerance: float = 0.0, structure: str = "auto",
                 hu_conversion: str = "auto", mu_water: float = MU_WATER, max_memory: int = 0,
                 samples_per_view: int = 16384, expected_drrs: int = 100, backend: str = "simd",
                 device: str = "", tolerance_check: str = "certified", seed: int = 1,
                 **planning_views):
        if not isinstance(volume, Volume):
            raise TypeError("Projector takes a shellrt.Volume "
                            "(shellrt.Volume(array, spacing, origin) wraps a numpy array)")
        geometry = {**_GEOMETRY, "angles": 8, **_views(planning_views)}
        # A call's views: the planning geometry, one view, unless the call says otherwise.
        self._defaults = {**geometry, "angles": 1, "start_angle": 0.0, "angle_step": None}
        request = _request(**geometry, tolerance=tolerance, structure=structure,
                           hu_conversion=hu_conversion, mu_water=mu_water, backend=backend,
                           device=device, max_memory=max_memory,
                           samples_per_view=samples_per_view, tolerance_check=tolerance_check,
                           seed=seed)
        self._core = _core._projector(volume, request, int(expected_drrs))

    structure = property(lambda self: self._core.structure, doc="'dda' or 'shell'.")
    plan = property(lambda self: self._core.plan, doc="Why the planner chose it.")
    explain = property(lambda self: self._core.explain, doc="The planner's estimates.")
    backend = property(lambda self: self._core.backend, doc="What the images are traced on.")
    regions = property(lambda self: self._core.regions, doc="Regions (voxels for the DDA).")
    nbytes = property(lambda self: self._core.bytes,
                      doc="Bytes held: the structure, and the exact DDA that measures it.")
    build_s = property(lambda self: self._core.build_s,
                       doc="Seconds spent sampling, planning, partitioning and building.")
    tolerance = property(lambda self: self._core.tolerance)
    note = property(lambda self: self._core.note)

    def __repr__(self) -> str:
        return (f"<shellrt.Projector {self.structure} over {self.regions} regions, "
                f"{self.nbytes / 1e6:.1f} MB, on {self.backend}>")

    def drr(self, *, exponential: bool = False, **views) -> DRRResult:
        """DRRs of the views the geometry keywords of :func:`drr` describe: by default one view
        of the planning geometry (its detector, distances, isocenter) at start_angle 0."""
        # Only the request's geometry is read: the rest was fixed when the projector was built.
        request = _request(**{**self._defaults, **_views(views)}, tolerance=self.tolerance,
                           structure="auto", hu_conversion="none", mu_water=MU_WATER,
                           backend="scalar", device="", max_memory=0, samples_per_view=1)
        return DRRResult(**_core._projector_drr(self._core, request, bool(exponential)))


_GEOMETRY = {
    "sad": 1000.0, "sid": 1500.0, "resolution": (512, 512), "size": (400.0, 400.0),
    "normal": (0.0, -1.0, 0.0), "vup": (0.0, 0.0, 1.0), "center": None, "isocenter": None,
    "angles": 1, "start_angle": 0.0, "angle_step": None,
}


def _views(given: dict) -> dict:
    unknown = sorted(set(given) - set(_GEOMETRY))
    if unknown:
        raise TypeError(f"unknown view keyword {unknown[0]!r} (the geometry keywords of drr: "
                        f"{', '.join(_GEOMETRY)})")
    return given


def _rays(rays) -> np.ndarray:
    # A DLPack producer (torch, cupy on the host) is viewed without a copy; numpy keeps a
    # C-contiguous float32 array as it is.
    if hasattr(rays, "__dlpack__") and not isinstance(rays, np.ndarray):
        rays = np.from_dlpack(rays)
    a = np.ascontiguousarray(rays, dtype=np.float32)
    if a.ndim != 2 or a.shape[1] not in (6, 8):
        raise ValueError("rays must be an (N, 6) array of ox,oy,oz,dx,dy,dz or an (N, 8) array "
                         f"with t_min,t_max; got shape {a.shape}")
    return a


def backproject(rays, weights, shape: Sequence[int], spacing=(1.0, 1.0, 1.0),
                origin=(0.0, 0.0, 0.0)) -> np.ndarray:
    """The adjoint of exact path integrals: per voxel of a volume of ``shape`` (z, y, x), the
    sum over rays of weight x the ray's length in the voxel (mm), float64 [z, y, x].

    rays: (N, 8) origin, direction, t_min, t_max (float64 is taken as it is); weights: (N,).
    With the path integrals of :func:`trace` over the exact 3D-DDA it is the matched pair a
    reconstruction (SIRT, CGLS) needs: <A x, y> = <x, A^T y> to double rounding.
    """
    if len(shape) != 3 or any(int(n) < 1 for n in shape):
        raise ValueError(f"shape must be (z, y, x) with at least one voxel each; got {tuple(shape)}")
    a = np.ascontiguousarray(rays, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 8:
        raise ValueError(f"rays must be an (N, 8) array of origin, direction, t_min, t_max; got "
                         f"shape {a.shape}")
    w = np.ascontiguousarray(weights, dtype=np.float64).reshape(-1)
    if w.shape[0] != a.shape[0]:
        raise ValueError(f"{w.shape[0]} weights for {a.shape[0]} rays")
    grid = np.zeros(tuple(int(n) for n in shape), dtype=np.float32)
    return _core._RayOperator(grid, tuple(spacing), tuple(origin)).back_project(a, w)


def trace(
    source: Union[Volume, Scene],
    rays,
    *,
    query: str = "integrals",
    structure: str = "auto",
    hu_conversion: str = "auto",
    mu_water: float = MU_WATER,
    backend: str = "simd",
    device: str = "",
):
    """Your own rays through a scene's Shell, or a volume exactly (the 3D-DDA), as shellrt trace.

    rays: (N, 6) ox,oy,oz,dx,dy,dz in mm (t from 0 to infinity) or (N, 8) with t_min, t_max;
    a C-contiguous float32 (N, 8) array is traced in place. Rays may start inside the volume.

    query='integrals' returns float32 (N,) path integrals in value x mm. query='regions' returns
    a dict of equal-length arrays 'ray', 'region', 't_enter', 't_exit' (in the ray's parameter)
    and 'value', one entry per region crossed (voxels for a Volume), in ray order.
    """
    a = _rays(rays)
    if isinstance(source, Scene):
        out = _core._trace_scene(source, a, query, structure, backend, device)
    elif isinstance(source, Volume):
        out = _core._trace_volume(source, a, query, structure, backend, device, hu_conversion,
                                  float(mu_water))
    else:
        raise TypeError("trace takes a shellrt.Volume or a shellrt.Scene")
    return out["integrals"] if query == "integrals" else out


def render(
    mesh: str,
    *,
    size: Sequence[int] = (1024, 1024),
    resolution: int = 128,
    eye: Optional[Sequence[float]] = None,
    look_at: Optional[Sequence[float]] = None,
    view_from: Sequence[float] = (0.3, 0.2, 1.0),
    up: Sequence[float] = (0.0, 1.0, 0.0),
    fov: float = 40.0,
    light: Sequence[float] = (0.5, 1.0, 0.8),
    structure: str = "shell",
    backend: str = "scalar",
    device: str = "",
) -> np.ndarray:
    """A shaded uint8 (H, W) image of a mesh file (OFF, OBJ, PLY, STL), as shellrt render.

    The mesh is voxelised (resolution voxels along its longest side) into object lists walked
    by 'shell' or 'kdrope'; a primary ray per pixel and a shadow ray per hit towards light.
    Without eye, the camera frames the mesh from the direction view_from.
    """
    w, h = (int(v) for v in _pair(size, "size"))
    return _core._render(mesh, (w, h), int(resolution), None if eye is None else tuple(eye),
                         None if look_at is None else tuple(look_at), tuple(view_from), tuple(up),
                         float(fov), tuple(light), structure, backend, device)
