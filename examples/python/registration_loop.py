"""A 2D/3D-registration-style loop: many DRRs of one CT at poses that change every iteration,
each timed, the way an optimiser calls a DRR generator (shellrt, docs/python.md).

    pip install .                                   # at the repository root
    python examples/python/registration_loop.py     # the embedded phantom
    python examples/python/registration_loop.py data/head-ct.mha --views 200 --size 256

Each iteration renders one view at a pose (an angle about vup and an isocenter shift) and
scores it against a fixed "target" view by normalised cross-correlation, stepping the pose
towards the better score: a crude search, there to make the loop look like its real users.
The loop runs twice on the same poses: with shellrt.drr, which plans and builds on every call,
and with a shellrt.Projector, planned and built once; it prints the time per DRR of each and
checks that the two gave the same images.
"""

import argparse
import time

import numpy as np

import shellrt


def ncc(a, b):
    a = a - a.mean()
    b = b - b.mean()
    return float((a * b).sum() / np.sqrt((a * a).sum() * (b * b).sum() + 1e-30))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("volume", nargs="?", help="a CT (MetaImage, NRRD, NIfTI, DICOM folder); "
                        "default: the embedded phantom")
    parser.add_argument("--views", type=int, default=100, help="DRRs in the loop")
    parser.add_argument("--size", type=int, default=256, help="detector pixels per side")
    parser.add_argument("--tolerance", type=float, default=0.0,
                        help="relative error body rays may have (0: exact)")
    parser.add_argument("--backend", default="simd", choices=shellrt.backends(),
                        help="what the DRRs are traced on (default simd)")
    args = parser.parse_args()

    volume = shellrt.read_volume(args.volume) if args.volume else shellrt.phantom()
    extent = np.array(volume.shape[::-1]) * np.array(volume.spacing)
    detector = 1.5 * 1500.0 / 1000.0 * float(extent.max())
    geometry = dict(sad=1000.0, sid=1500.0, resolution=(args.size, args.size), size=detector,
                    backend=args.backend)
    if args.tolerance:
        geometry["tolerance"] = args.tolerance
    centre = np.array(volume.origin) + 0.5 * (np.array(volume.shape[::-1]) - 1) * np.array(
        volume.spacing)

    start = time.perf_counter()
    target = shellrt.drr(volume, start_angle=30.0, isocenter=tuple(centre + [5.0, 0.0, 3.0]),
                         **geometry)
    print(f"target view: {target.structure} ({target.plan}); "
          f"{time.perf_counter() - start:.3f} s with planning")
    if target.note:
        print(target.note)

    def search(render):
        """The loop: each pose's DRR timed; returns the times, the images, the best pose."""
        angle, shift = 20.0, np.zeros(3)
        best = -2.0
        times, images = [], []
        rng = np.random.default_rng(0)
        for _ in range(args.views):
            trial_angle = angle + rng.normal(0.0, 2.0)
            trial_shift = shift + rng.normal(0.0, 1.0, 3)
            t = time.perf_counter()
            view = render(start_angle=trial_angle, isocenter=tuple(centre + trial_shift))
            times.append(time.perf_counter() - t)
            images.append(view.images[0])
            score = ncc(view.images[0], target.images[0])
            if score > best:
                best, angle, shift = score, trial_angle, trial_shift
        return np.array(times), images, (angle, shift, best)

    replanned, replanned_images, pose = search(lambda **p: shellrt.drr(volume, **p, **geometry))
    start = time.perf_counter()
    projector = shellrt.Projector(volume, expected_drrs=args.views, **geometry)
    built = time.perf_counter() - start
    planned_once, projected_images, _ = search(projector.drr)
    same = all(np.array_equal(a, b) for a, b in zip(replanned_images, projected_images))
    print(f"{args.views} DRRs of {args.size}x{args.size} through {volume.shape} voxels "
          f"(z, y, x) on {projector.backend}, median (mean) per DRR:")
    print(f"  shellrt.drr, planned every call: {1e3 * np.median(replanned):.1f} ms "
          f"({1e3 * replanned.mean():.1f})")
    print(f"  shellrt.Projector ({projector.structure}, built in {built:.3f} s): "
          f"{1e3 * np.median(planned_once):.1f} ms ({1e3 * planned_once.mean():.1f}), "
          f"{np.median(replanned) / np.median(planned_once):.2f}x; images "
          f"{'identical' if same else 'differ (a lossy structure: each within the tolerance)'}")
    angle, shift, best = pose
    print(f"best pose: angle {angle:.1f} deg (target 30), shift {np.round(shift, 1)} mm "
          f"(target [5 0 3]), NCC {best:.4f}")


if __name__ == "__main__":
    main()
