"""DRRs of many CTs over a Dask cluster: one task per group of views, one file per view.

``run(cts, views, output, client=...)`` sends the views of every CT to a ``dask.distributed``
cluster. Each worker reads a CT (or builds or loads its scene) once and keeps it in an LRU
cache sized by the worker's memory limit; each view is traced by ``shellrt.drr`` on the worker,
planned on its own (so its image never depends on which worker or which group traced it), and
written atomically to ``output/<ct>/view-NNNN.npy``. ``output/manifest.json`` lists every
view with its status, error, plan and measured error; a re-run skips the views it lists as done
whose files still have their size. A killed worker's tasks run again elsewhere; a CT that
cannot be read fails its own views with shellrt's one-line message. See docs/batch.md.

``python -m shellrt.batch`` (or ``shellrt-batch``) is the command line of the same function.
"""

from __future__ import annotations

import collections
import contextlib
import json
import os
import sys
import threading
import time
import uuid
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable, Optional, Sequence, Union

import numpy as np

import shellrt
from shellrt._batch_folder import (MANIFEST, MANIFEST_FORMAT, _check_folder, _done_before,
                                   _folder_name, _one_line, _read_manifest, _remove_partials,
                                   _write_atomic, _write_manifest)
from shellrt._batch_options import FORMATS, _Refusal, _cts, _numbers, _parser

__all__ = ["BatchSummary", "expand_views", "run", "main"]

"""The suffix of a file still being written: never a finished output, removed by a re-run."""

GEOMETRY_KEYS = ("sad", "sid", "resolution", "size", "normal", "vup", "center", "isocenter",
                 "angles", "start_angle", "angle_step")
SCENE_KEYS = ("partitioner", "max_deviation", "threshold", "layout", "max_memory", "device")


@dataclass
class BatchSummary:
    """What a run did: views traced now, skipped as done before, failed, and why."""

    done: int = 0
    skipped: int = 0
    failed: int = 0
    total: int = 0
    seconds: float = 0.0
    views_per_second: float = 0.0
    """Views traced now per second of the whole run (submission to the last result)."""
    errors: dict = field(default_factory=dict)
    """Each distinct error message with the number of views it failed."""
    manifest: str = ""

    @property
    def ok(self) -> bool:
        return self.failed == 0

    def lines(self) -> list:
        out = [f"{self.done} done, {self.skipped} skipped (done before), {self.failed} failed, "
               f"of {self.total} views in {self.seconds:.2f} s ({self.views_per_second:.2f} "
               f"views/s); manifest {self.manifest}"]
        out += [f"failed ({n} views): {message}" for message, n in self.errors.items()]
        return out


def _plain(value):
    """A keyword's value as JSON keeps it (numpy scalars and tuples to numbers and lists)."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def expand_views(views: Union[Mapping, Sequence[Mapping]]) -> list:
    """One dict of shellrt.drr geometry keywords per view, each with angles=1.

    views: drr's geometry keywords (sad, sid, resolution, size, normal, vup, center, isocenter,
    angles, start_angle, angle_step), or a list of such dicts. A dict of `angles` views becomes
    that many, view k at start_angle + k * angle_step (360 / angles by default), computed as
    shellrt.drr computes it, so that a view's image equals the k-th of drr's run bit for bit.
    """
    groups = [views] if isinstance(views, Mapping) else list(views)
    if not groups:
        raise ValueError("no views: give drr's geometry keywords or a list of them")
    out = []
    for group in groups:
        if not isinstance(group, Mapping):
            raise TypeError("views takes a dict of drr's geometry keywords or a list of dicts")
        unknown = sorted(set(group) - set(GEOMETRY_KEYS))
        if unknown:
            raise ValueError(f"unknown view keyword {unknown[0]} "
                             f"(one of {', '.join(GEOMETRY_KEYS)})")
        angles = int(group.get("angles", 1))
        if angles < 1:
            raise ValueError("angles must be at least 1")
        step = group.get("angle_step")
        step = 360.0 / angles if step is None else float(step)
        start = float(group.get("start_angle", 0.0))
        base = {k: _plain(v) for k, v in group.items()
                if k not in ("angles", "start_angle", "angle_step") and v is not None}
        for k in range(angles):
            out.append({**base, "start_angle": start + k * step})
    return out


# --- on the workers ---------------------------------------------------------------------------

class _Cache:
    """A worker's volumes and scenes, least recently used first out, within a byte budget.

    A CT that several of the worker's threads ask for at once is read once: the others wait on
    its gate. `loads` counts the reads and builds, which the tests check."""

    def __init__(self):
        self._items = collections.OrderedDict()
        self._bytes = 0
        self._lock = threading.Lock()
        self._gates = {}
        self.loads = 0

    def get(self, key, load: Callable, budget: float):
        with self._lock:
            if key in self._items:
                self._items.move_to_end(key)
                return self._items[key][0]
            gate = self._gates.setdefault(key, threading.Lock())
        with gate:
            with self._lock:
                if key in self._items:
                    self._items.move_to_end(key)
                    return self._items[key][0]
            try:
                value, size = load()
            finally:
                with self._lock:
                    self._gates.pop(key, None)
            with self._lock:
                self.loads += 1
                if size <= budget:
                    self._items[key] = (value, size)
                    self._bytes += size
                    while self._bytes > budget:
                        _, (_, dropped) = self._items.popitem(last=False)
                        self._bytes -= dropped
            return value

    def keys(self) -> list:
        with self._lock:
            return list(self._items)


_cache = _Cache()


def _budget(fraction: float) -> float:
    """The cache's share of this worker's memory limit (of the machine's memory without one)."""
    limit = 0
    with contextlib.suppress(ImportError, ValueError):
        from distributed import get_worker
        limit = get_worker().memory_manager.memory_limit or 0
    if not limit:
        import psutil
        limit = psutil.virtual_memory().total
    return fraction * limit


def _source(task: dict):
    path = task["ct"]
    stat = os.stat(path) if os.path.exists(path) else None
    # The file's size and time are in the key: a CT rewritten between runs is read again.
    key = (path, (stat.st_size, stat.st_mtime_ns) if stat else None, json.dumps(task["scene"]))

    def load():
        if path.endswith(".shell"):
            scene = shellrt.Scene.load(path)
            return scene, scene.structure_bytes
        volume = shellrt.read_volume(path)
        if task["scene"] is None:
            return volume, volume.array.nbytes
        scene = shellrt.Scene(volume, hu_conversion=task["trace"]["hu_conversion"],
                              mu_water=task["trace"]["mu_water"], **task["scene"])
        return scene, scene.structure_bytes

    return _cache.get(key, load, _budget(task["cache_fraction"]))


def _image_writer(image: np.ndarray, fmt: str) -> Callable:
    if fmt == "npy":
        return lambda f: np.save(f, image, allow_pickle=False)
    return lambda f: f.write(np.ascontiguousarray(image, dtype="<f4").tobytes())


def _worker_address() -> str:
    with contextlib.suppress(ImportError, ValueError):
        from distributed import get_worker
        return get_worker().address
    return ""


def _runs(views: list) -> list:
    """The task's views cut into runs that one shellrt.drr call traces at exactly their angles:
    consecutive views of one geometry whose angles are a0 + j * step, computed in floating
    point as drr computes view j's. Returns (views, a0, step) for each run."""
    runs = []
    for v in views:
        p = v["params"]
        if runs:
            members, a0, step = runs[-1]
            first = members[0]["params"]
            same = all(p.get(k) == first.get(k) for k in set(p) | set(first)
                       if k != "start_angle")
            if same:
                j = len(members)
                step = p["start_angle"] - a0 if step is None else step
                if a0 + j * step == p["start_angle"]:
                    runs[-1] = (members + [v], a0, step)
                    continue
        runs.append(([v], p["start_angle"], None))
    return runs


def _trace_task(task: dict) -> list:
    """Traces and writes a group of one CT's views; returns one record per view.

    The views of a run (see _runs) are planned and traced together by one shellrt.drr call, so
    that they share its plan and its build, as in a single-process drr call of those views. A
    CT or a view that shellrt refuses is that view's failure (its message), not the task's: it
    would fail the same way anywhere. Writing errors are raised, so that Dask retries them."""
    where = _worker_address()
    try:
        source = _source(task)
    except Exception as error:  # shellrt's InputError, ValueError, ...: the CT's own failure
        message = _one_line(error)
        return [{"id": v["id"], "status": "failed", "error": message, "worker": where}
                for v in task["views"]]
    records = []
    pending = _runs(task["views"])
    while pending:
        members, a0, step = pending.pop(0)
        geometry = {k: x for k, x in members[0]["params"].items() if k != "start_angle"}
        start = time.perf_counter()
        try:
            r = shellrt.drr(source, angles=len(members), start_angle=a0,
                            angle_step=step if step is not None else 0.0, **geometry,
                            **task["trace"])
        except Exception as error:
            if len(members) > 1:
                # One refused view (its source inside the volume, ...) fails alone: the run's
                # views are traced one by one.
                pending[:0] = [([v], v["params"]["start_angle"], None) for v in members]
            else:
                records.append({"id": members[0]["id"], "status": "failed",
                                "error": _one_line(error), "worker": where})
            continue
        seconds = (time.perf_counter() - start) / len(members)
        plan = {"structure": r.structure, "plan": r.plan, "tolerance": r.tolerance,
                "measured": r.measured, "error_worst": r.error_worst,
                "error_mean": r.error_mean, "body_rays": r.body_rays, "regions": r.regions,
                "note": r.note, "views_planned_together": len(members)}
        for v, image in zip(members, r.images):
            size = _write_atomic(v["output"], _image_writer(image, task["format"]))
            records.append({"id": v["id"], "status": "done", "error": None, "bytes": size,
                            "shape": list(image.shape), "worker": where, "seconds": seconds,
                            "plan": plan})
    return records


# --- on the client ----------------------------------------------------------------------------

def _connect(client, scheduler, local_workers):
    """The client to send work to, and what to close after the run (none for the caller's)."""
    if client is not None:
        return client, []
    from distributed import Client, LocalCluster
    if scheduler is not None:
        client = Client(scheduler, timeout="20s")
        return client, [client]
    # A trace runs on every core already, on either CPU backend: one thread a worker. The
    # scheduler's HTTP server takes any free port on the loopback, not 8787 that another cluster
    # may hold.
    cluster = LocalCluster(n_workers=int(local_workers), threads_per_worker=1, processes=True,
                           dashboard_address="127.0.0.1:0")
    client = Client(cluster)
    return client, [client, cluster]


def run(
    cts: Sequence[Union[str, os.PathLike]],
    views: Union[Mapping, Sequence[Mapping]],
    output: Union[str, os.PathLike],
    *,
    client=None,
    scheduler: Optional[str] = None,
    local_workers: Optional[int] = None,
    tolerance: float = 0.0,
    structure: str = "auto",
    hu_conversion: str = "auto",
    mu_water: float = shellrt.MU_WATER,
    exponential: bool = False,
    backend: str = "simd",
    device: str = "",
    max_memory: int = 0,
    samples_per_view: int = 16384,
    scene: Optional[Mapping] = None,
    format: str = "npy",
    views_per_task: int = 1,
    retries: int = 2,
    cache_fraction: float = 0.25,
    overwrite: bool = False,
    progress: Optional[Callable[[dict], None]] = None,
) -> BatchSummary:
    """DRRs of every CT at every view on a Dask cluster, one file per view under `output`.

    cts: paths that shellrt.read_volume reads (or scene files, .shell), seen by every worker at
    the same path (a shared file system). views: see expand_views. One of client (a
    distributed.Client), scheduler (its address) or local_workers (a LocalCluster of that many
    one-thread worker processes, started and closed here; call run under
    ``if __name__ == "__main__":`` then, as the processes re-import the script). The trace
    keywords (tolerance, structure, hu_conversion, ...) are shellrt.drr's, passed to every
    view. scene: Scene keywords
    (partitioner, max_deviation, threshold, layout) to build each CT's Scene once per worker
    and trace views through it instead of planning each from the volume.

    Writes output/<ct>/view-NNNN.<format> ('npy', or 'raw': float32, row 0 first) atomically
    and output/manifest.json. Views the manifest lists as done, whose files have their size,
    are skipped; a done view asked again with other parameters is refused unless overwrite.
    views_per_task views of a CT go to a worker together; retries: how often Dask reruns a
    task that raised (a write that failed); a worker that dies has its tasks moved anyway.
    cache_fraction: the share of a worker's memory limit its cache of CTs may take.
    progress(entry) is called on the client with each view's manifest entry once it is done
    or failed.
    Returns a BatchSummary; raises ValueError, InputError or OutputError before any work for
    bad arguments, an unreadable manifest or a folder with files not its own.
    """
    if sum(x is not None for x in (client, scheduler, local_workers)) != 1:
        raise ValueError("pass one of client (a distributed.Client), scheduler (its address) "
                         "and local_workers (a number of local worker processes)")
    if local_workers is not None and int(local_workers) < 1:
        raise ValueError("local_workers must be at least 1")
    if format not in FORMATS:
        raise ValueError(f"unknown format {format} ({' or '.join(FORMATS)})")
    if int(views_per_task) < 1:
        raise ValueError("views_per_task must be at least 1")
    if int(retries) < 0:
        raise ValueError("retries must be at least 0")
    if not 0.0 < float(cache_fraction) <= 1.0:
        raise ValueError("cache_fraction must lie in (0, 1]")
    if isinstance(cts, (str, os.PathLike)):
        cts = [cts]
    cts = [os.path.abspath(os.fspath(ct)) for ct in cts]
    if not cts:
        raise ValueError("no CTs")
    if scene is not None:
        unknown = sorted(set(scene) - set(SCENE_KEYS))
        if unknown:
            raise ValueError(f"unknown scene keyword {unknown[0]} "
                             f"(one of {', '.join(SCENE_KEYS)})")
        scene = {k: _plain(v) for k, v in scene.items()}
    per_view = expand_views(views)
    trace = {"tolerance": float(tolerance), "structure": structure,
             "hu_conversion": hu_conversion, "mu_water": float(mu_water),
             "exponential": bool(exponential), "backend": backend, "device": device,
             "max_memory": int(max_memory), "samples_per_view": int(samples_per_view)}

    root = Path(output).absolute()
    if root.exists() and not root.is_dir():
        raise shellrt.OutputError(f"{root}: exists and is not a folder")
    manifest_path = root / MANIFEST
    old = _read_manifest(manifest_path) if manifest_path.exists() else {"views": []}
    entries = {e["output"]: e for e in old["views"]}
    if root.exists():
        _check_folder(root, set(entries))

    # A CT keeps the folder an earlier run gave it; a new one takes its file's name, made unique.
    folders = {e["ct"]: e["output"].split("/")[0] for e in old["views"]}
    taken = set(folders.values())
    for ct in cts:
        if ct not in folders:
            name, n = _folder_name(ct), 2
            while name in taken:
                name, n = f"{_folder_name(ct)}-{n}", n + 1
            folders[ct] = name
            taken.add(name)

    ext = "npy" if format == "npy" else "raw"
    wanted, skipped = [], 0
    for ct in dict.fromkeys(cts):
        for k, params in enumerate(per_view):
            rel = f"{folders[ct]}/view-{k:04d}.{ext}"
            entry = {"ct": ct, "view": k, "params": params, "trace": trace, "scene": scene,
                     "format": format, "output": rel}
            before = entries.get(rel)
            same = before is not None and all(before.get(key) == value
                                              for key, value in entry.items())
            if same and _done_before(before, root):
                skipped += 1
                continue
            if before is not None and not same and before.get("status") == "done" \
                    and not overwrite:
                raise shellrt.OutputError(
                    f"{root / rel}: made by an earlier run with other parameters; write to "
                    "another folder, or pass overwrite=True (--overwrite)")
            wanted.append(entry)
    summary = BatchSummary(skipped=skipped, total=skipped + len(wanted),
                           manifest=str(manifest_path))
    manifest = {"format": MANIFEST_FORMAT, "views": list(entries.values())}
    if not wanted:
        _finish(summary, manifest, manifest_path, 0.0)
        return summary

    # Connected before anything is written: a scheduler that cannot be reached leaves the
    # folder as it was.
    client, to_close = _connect(client, scheduler, local_workers)
    started = time.perf_counter()
    futures = {}
    try:
        root.mkdir(parents=True, exist_ok=True)
        for entry in wanted:
            entry.update(status="pending", error=None)
            entries[entry["output"]] = entry
            (root / folders[entry["ct"]]).mkdir(exist_ok=True)
        manifest["views"] = list(entries.values())
        # Partial files of a run whose worker died while writing: never an output, so dropped.
        _remove_partials(root, {".", *folders.values()})
        _write_manifest(manifest_path, manifest)
        from distributed import as_completed
        by_ct = collections.defaultdict(list)
        for entry in wanted:
            by_ct[entry["ct"]].append(entry)
        run_id = uuid.uuid4().hex[:8]
        for ct, group in by_ct.items():
            for i in range(0, len(group), int(views_per_task)):
                chunk = group[i:i + int(views_per_task)]
                task = {"ct": ct, "scene": scene, "trace": trace, "format": format,
                        "cache_fraction": float(cache_fraction),
                        "views": [{"id": e["output"], "params": e["params"],
                                   "output": str(root / e["output"])} for e in chunk]}
                future = client.submit(_trace_task, task, retries=int(retries), pure=False,
                                       key=f"shellrt-batch-{run_id}-{len(futures)}")
                futures[future] = chunk
        written = time.monotonic()
        for future in as_completed(futures):
            try:
                # A result lost with a worker that died after the task finished is computed
                # again (its files rewritten, the same bits): result() waits for it.
                records = future.result()
            except Exception as error:
                # A task that raised after its retries, or whose workers kept dying (KilledWorker).
                records = [{"id": e["output"], "status": "failed", "error": _one_line(error)}
                           for e in futures[future]]
            # Released at once: a result lost with its worker later is not computed again.
            future.release()
            for record in records:
                entry = entries[record.pop("id")]
                entry.update(record)
                summary.done += entry["status"] == "done"
                summary.failed += entry["status"] == "failed"
                if entry["status"] == "failed":
                    summary.errors[entry["error"]] = summary.errors.get(entry["error"], 0) + 1
                if progress is not None:
                    progress(entry)
            # The manifest is rewritten at most once a second: it lists every view, and a
            # batch of many views would otherwise spend its time rewriting it.
            if time.monotonic() - written > 1.0:
                _write_manifest(manifest_path, manifest)
                written = time.monotonic()
    finally:
        for future in futures:
            future.release()
        for resource in to_close:
            resource.close()
        _remove_partials(root, {".", *folders.values()})
        _finish(summary, manifest, manifest_path, time.perf_counter() - started)
    return summary


def _finish(summary: BatchSummary, manifest: dict, path: Path, seconds: float) -> None:
    summary.seconds = seconds
    summary.views_per_second = summary.done / seconds if seconds > 0 else 0.0
    manifest["summary"] = {k: v for k, v in asdict(summary).items() if k != "manifest"}
    # A folder that could not be made has no manifest to write: its error is the one raised.
    if path.parent.is_dir():
        _write_manifest(path, manifest)


# --- the command line -------------------------------------------------------------------------

def main(argv: Optional[Sequence[str]] = None) -> int:
    args = _parser().parse_args(argv)
    try:
        cts = _cts(args)
        geometry = {"sad": args.sad, "sid": args.sid,
                    "resolution": _numbers(args.r, (1, 2), "-r", int),
                    "size": _numbers(args.z, (1, 2), "-z"), "normal": _numbers(args.n, (3,), "-n"),
                    "vup": _numbers(args.vup, (3,), "--vup"), "angles": args.a,
                    "start_angle": args.start_angle, "angle_step": args.N}
        if args.c is not None:
            geometry["center"] = _numbers(args.c, (1, 2), "-c")
        if args.o is not None:
            geometry["isocenter"] = _numbers(args.o, (3,), "-o")
        scene = {k: getattr(args, k) for k in ("partitioner", "max_deviation", "threshold",
                                                "layout") if getattr(args, k) is not None}
        summary = run(cts, geometry, args.output, scheduler=args.scheduler,
                      local_workers=None if args.scheduler else (args.local_workers or 1),
                      tolerance=args.tolerance, structure=args.structure,
                      hu_conversion=args.hu_conversion, mu_water=args.mu_water,
                      exponential=args.e, backend=args.backend, device=args.device,
                      format=args.format,
                      scene=scene or None, views_per_task=args.views_per_task,
                      retries=args.retries, overwrite=args.overwrite)
    except (_Refusal, ValueError, TypeError, OSError) as error:
        print(f"shellrt-batch: {_one_line(error)}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(asdict(summary)))
    else:
        print("\n".join(summary.lines()))
    return 0 if summary.ok else 1


if __name__ == "__main__":
    # Through the module's importable name: the workers unpickle shellrt.batch's task function
    # by reference, where __main__'s would be pickled by value (with its cache and its locks).
    from shellrt.batch import main as batch_main
    sys.exit(batch_main())
