"""shellrt's projection-matrix files and PFM/PGM images against plastimatch's, same CT and options.

    python3 compare_plastimatch_geometry.py PLASTIMATCH SHELLRT CT.mha SCRATCH

Geometry: both write each view's camera file (-G, geometry only) for the same options; every
number must agree within 1e-6 of its size (plastimatch prints 9 digits). Cases: an oblique normal,
vup, image centre, isocenter, SAD and SID on a non-square detector; a sweep of views, which
plastimatch makes without -n (its first view is that of -n "1 0 0"); a start angle, which
plastimatch 1.9.4 reads in radians. Images: -t pfm and -t pgm (--autoscale) open as plastimatch's
do, same header; their body pixels agree as compare_plastimatch.py's raw images do.
Standard library only: the CI runs it with the system's python3.
"""

import array
import math
import subprocess
import sys
from pathlib import Path

plastimatch, shellrt, ct, scratch = sys.argv[1:5]
scratch = Path(scratch)
scratch.mkdir(parents=True, exist_ok=True)


def run(tool, options, prefix, extra=()):
    command = [tool, "drr", "-I", ct, *options, "-O", str(scratch / prefix), *extra]
    if tool == shellrt:
        command.append("--force")
    subprocess.run(command, check=True, capture_output=True)


def numbers(path):
    return [float(w) for w in path.read_text().split() if w not in ("Extrinsic", "Intrinsic")]


radian = 180.0 / math.pi
cases = {
    "oblique": (["-r", "31 17", "-z", "300 200", "-n", "0.3 -1 0.2", "--vup", "0.1 0 1",
                 "-c", "10 4.5", "-o", "5 -3 2", "--sad", "700", "--sid", "1100"], [], 1),
    "sweep": (["-r", "16 12", "-z", "400 300", "-o", "1 2 3", "-a", "3", "-N", "40"],
              ["-n", "1 0 0"], 3),
    "start": (["-r", "16 12", "-z", "400 300", "-o", "1 2 3"],
              ["-n", "1 0 0", "-y", repr(0.5 * radian)], 1),
}
for name, (common, ours_only, views) in cases.items():
    plastimatch_start = ["-y", "0.5"] if name == "start" else []
    run(plastimatch, common + plastimatch_start + ["-G"], name + "-plastimatch-")
    run(shellrt, common + ours_only + ["-G"], name + "-shellrt-")
    for k in range(views):
        theirs = numbers(scratch / f"{name}-plastimatch-{k:04d}.txt")
        ours = numbers(scratch / f"{name}-shellrt-{k:04d}.txt")
        assert len(theirs) == len(ours) == 47, (name, k, len(theirs), len(ours))
        worst = max(abs(t - o) / max(1.0, abs(t)) for t, o in zip(theirs, ours))
        print(f"{name} view {k}: largest difference {worst:.2g}")
        assert worst <= 1e-6, (name, k, worst)

image = ["-r", "64 48", "-z", "400 300", "-n", "0 -1 0", "-P", "preprocess"]
ours_units = ["--mu-water", "0.02184", "-s", "0.1"]


def pfm(path):
    data = path.read_bytes()
    magic, size, scale, rest = data.split(b"\n", 3)
    values = array.array("f")
    values.frombytes(rest)
    return (magic, size, scale), values


def pgm(path):
    words = [w for line in path.read_text().splitlines() if not line.startswith("#")
             for w in line.split()]
    return words[:4], [int(w) for w in words[4:]]


run(plastimatch, image + ["-t", "pfm"], "plastimatch-")
run(shellrt, image + ["-t", "pfm"], "shellrt-", ours_units)
pgm_options = ["-t", "pgm", "--autoscale", "--autoscale-range", "0 60000"]
run(plastimatch, image + pgm_options, "plastimatch-")
run(shellrt, image + pgm_options, "shellrt-", ours_units)
for kind, read in (("pfm", pfm), ("pgm", pgm)):
    their_header, theirs = read(scratch / f"plastimatch-0000.{kind}")
    our_header, ours = read(scratch / f"shellrt-0000.{kind}")
    assert their_header == our_header, (kind, their_header, our_header)
    assert len(theirs) == len(ours) == 64 * 48, (kind, len(theirs), len(ours))
    edge = 0.1 * max(ours)
    ratios = sorted(t / o for t, o in zip(theirs, ours) if o > edge)
    median = ratios[len(ratios) // 2]
    print(f"{kind}: {len(ratios)} body pixels, median ratio {median:.4f}")
    assert abs(median - 1.0) <= 0.01, (kind, median)
print("plastimatch: same geometry files and images")
