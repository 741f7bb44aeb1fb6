"""The command line of shellrt.batch (python -m shellrt.batch, shellrt-batch): its options, as
shellrt drr's geometry options (plastimatch's names), and their refusals."""
from __future__ import annotations

import argparse
from pathlib import Path
from typing import Sequence

import shellrt
from shellrt._batch_folder import _one_line

FORMATS = ("npy", "raw")


class _Refusal(Exception):
    pass


def _numbers(text: str, count: Sequence[int], option: str, kind=float):
    try:
        values = [kind(v) for v in text.replace(",", " ").split()]
    except ValueError:
        values = []
    if len(values) not in count:
        raise _Refusal(f"{option} takes {' or '.join(map(str, count))} numbers: {text!r}")
    return values[0] if len(values) == 1 and 1 in count else values


def _cts(args) -> list:
    cts = list(args.cts)
    for listing in args.list or []:
        try:
            lines = Path(listing).read_text().splitlines()
        except OSError as error:
            raise _Refusal(f"{listing}: {error.strerror or _one_line(error)}")
        # Relative paths in a list are relative to the list's folder.
        base = Path(listing).parent
        cts += [str(base / line.strip()) for line in lines
                if line.strip() and not line.lstrip().startswith("#")]
    if not cts:
        raise _Refusal("no CTs: give their paths or --list FILE")
    return cts


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="shellrt-batch",
        description="DRRs of many CTs on a Dask cluster: one file per view under OUTPUT, with "
                    "a manifest; a re-run skips the views already done. Geometry options as "
                    "shellrt drr's (plastimatch's names).")
    p.add_argument("cts", nargs="*", metavar="CT", help="volumes (or .shell scenes)")
    p.add_argument("--list", action="append", metavar="FILE",
                   help="a file of CT paths, one a line (# comments)")
    p.add_argument("-O", "--output", required=True, metavar="FOLDER")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--scheduler", metavar="ADDRESS",
                       help="a running scheduler, tcp://host:8786")
    where.add_argument("--local-workers", type=int, metavar="N",
                       help="start a local cluster of N worker processes (default 1)")
    p.add_argument("--sad", type=float, default=1000.0)
    p.add_argument("--sid", type=float, default=1500.0)
    p.add_argument("-r", default="512 512", metavar='"W H"', help="detector pixels")
    p.add_argument("-z", default="400 400", metavar='"Wmm Hmm"', help="detector size")
    p.add_argument("-n", default="0 -1 0", metavar='"x y z"', help="isocenter to source")
    p.add_argument("--vup", default="0 0 1", metavar='"x y z"')
    p.add_argument("-c", metavar='"c r"', help="detector centre pixel")
    p.add_argument("-o", metavar='"x y z"', help="isocenter (default the volume's centre)")
    p.add_argument("-a", type=int, default=1, metavar="N", help="views")
    p.add_argument("--start-angle", type=float, default=0.0)
    p.add_argument("-N", type=float, metavar="DEG", help="angle step (default 360 / N)")
    p.add_argument("--tolerance", type=float, default=0.0)
    p.add_argument("--structure", default="auto", help="auto, shell or dda")
    p.add_argument("--hu-conversion", default="auto", help="auto, linear or none")
    p.add_argument("--mu-water", type=float, default=shellrt.MU_WATER)
    p.add_argument("-e", action="store_true", help="exp(-integral)")
    p.add_argument("--backend", default="simd", help="simd (default), scalar or opencl")
    p.add_argument("--device", default="", help="the OpenCL devices (shellrt drr's --device)")
    p.add_argument("--partitioner", help="build each CT's Scene once per worker with this "
                   "partitioner (octree, kdtree, bsp, voxels) and trace its Shell")
    p.add_argument("--max-deviation", type=float, help="the Scene's bound (default 0: lossless)")
    p.add_argument("--threshold", type=float, help="the Scene's std-dev threshold instead")
    p.add_argument("--layout", help="the Scene's Shell layout: paper, faces, compressed or narrow")
    p.add_argument("--format", default="npy", choices=FORMATS)
    p.add_argument("--views-per-task", type=int, default=1)
    p.add_argument("--retries", type=int, default=2)
    p.add_argument("--overwrite", action="store_true",
                   help="retrace views done before with other parameters")
    p.add_argument("--json", action="store_true", help="the summary as JSON")
    return p
