"""plastimatch's exact DRR and shellrt's, on the same CT and geometry, agree where they should.

    python3 compare_plastimatch.py PLASTIMATCH SHELLRT CT.mha SCRATCH

Both run with plastimatch's options (-I, -O, -r, -z, -n, -o, -P preprocess, -i exact, -t raw);
shellrt adds the two documented differences, plastimatch's water attenuation (--mu-water
0.02184) and its per-cm values (-s 0.1). plastimatch drops each ray's last voxel, so a body
pixel's ratio is not exactly 1: the median must be within 0.5 % and 93 % of body pixels within
5 % (measured on the head CT, 64 x 48: median 1.0006, 2nd-98th percentile 0.951-1.006).
Standard library only: the CI runs it with the system's python3.
"""

import array
import json
import subprocess
import sys
from pathlib import Path

plastimatch, shellrt, ct, scratch = sys.argv[1:5]
scratch = Path(scratch)
scratch.mkdir(parents=True, exist_ok=True)
info = json.loads(subprocess.run([shellrt, "info", ct, "--json"], check=True,
                                 capture_output=True, text=True).stdout)
iso = " ".join("%.6f" % (o + s * (d - 1) / 2)
               for o, s, d in zip(info["origin_mm"], info["spacing_mm"], info["dims"]))
common = ["-I", ct, "-r", "64 48", "-z", "400 300", "-n", "0 -1 0", "-o", iso,
          "-P", "preprocess", "-i", "exact", "-t", "raw"]
subprocess.run([plastimatch, "drr", *common, "-O", str(scratch / "plastimatch-")], check=True,
               capture_output=True)
subprocess.run([shellrt, "drr", *common, "-O", str(scratch / "shellrt-"), "--mu-water", "0.02184",
                "-s", "0.1", "--force"], check=True, capture_output=True)


def image(path):
    values = array.array("f")
    values.frombytes(path.read_bytes())
    return values


theirs = image(scratch / "plastimatch-0000.raw")
ours = image(scratch / "shellrt-0000.raw")
assert len(theirs) == len(ours) == 64 * 48, (len(theirs), len(ours))
edge = 0.1 * max(ours)
ratios = sorted(t / o for t, o in zip(theirs, ours) if o > edge)
median = ratios[len(ratios) // 2]
within = sum(abs(r - 1.0) <= 0.05 for r in ratios) / len(ratios)
print(f"{len(ratios)} body pixels: median ratio {median:.4f}, {100 * within:.1f} % within 5 %")
assert abs(median - 1.0) <= 0.005, median
assert within >= 0.93, within
print("plastimatch: same DRR")
