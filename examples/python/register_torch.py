"""2D/3D registration by gradient descent through exact DRRs (shellrt.torch).

A known rigid motion of the CT (5 degrees, 10 mm, about its centre) makes two target X-rays, an
AP and a lateral view; starting from no motion, Adam on the pose's 6 parameters maximises the
normalised cross-correlation of our DRRs with the targets, the gradient coming through the
exact line integrals. Prints the loss and the pose error as it goes, and with matplotlib saves
the loss curve and the final DRRs over the targets.

    python examples/python/register_torch.py [CT.mha] [--size 64] [--steps 150] [--plot out.png]

Without a CT it registers the embedded thorax phantom.
"""

from __future__ import annotations

import argparse
import math

import numpy as np
import torch

import shellrt
from shellrt.torch import Projector, rigid_pose


def similarity(a, b):
    """Normalised cross-correlation per image, over its pixels."""
    a = a - a.mean(dim=(-2, -1), keepdim=True)
    b = b - b.mean(dim=(-2, -1), keepdim=True)
    return (a * b).sum(dim=(-2, -1)) / (a.norm(dim=(-2, -1)) * b.norm(dim=(-2, -1)))


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("ct", nargs="?", help="a CT in HU; the embedded phantom without one")
    p.add_argument("--size", type=int, default=64, help="detector pixels per side")
    p.add_argument("--steps", type=int, default=150)
    p.add_argument("--plot", help="where to save the loss curve and overlays (needs matplotlib)")
    a = p.parse_args()

    ct = shellrt.read_volume(a.ct) if a.ct else shellrt.phantom()
    mu = np.clip((ct.array + 1000.0) / 1000.0, 0, None).astype(np.float32) * shellrt.MU_WATER
    z, y, x = mu.shape
    extent = max(s * n for s, n in zip(ct.spacing, (x, y, z)))
    sad, sdd = 600.0, 900.0
    projector = Projector(mu, ct.spacing, ct.origin, sdd=sdd, rows=a.size,
                          delx=1.2 * extent * sdd / sad / a.size)

    f64 = dict(dtype=torch.float64)
    centre = torch.tensor([o + s * (n - 1) / 2 for o, s, n in zip(ct.origin, ct.spacing, (x, y, z))],
                          **f64)
    about = rigid_pose(torch.zeros(3, **f64), centre)[0]
    back = rigid_pose(torch.zeros(3, **f64), torch.tensor([0.0, 0.0, -sad], **f64))[0]
    views = torch.stack([about @ rigid_pose(torch.tensor(r, **f64), torch.zeros(3, **f64))[0] @ back
                         for r in ([math.pi / 2, 0, 0], [0, math.pi / 2, 0])])

    def drrs(rotation, translation):
        motion = about @ rigid_pose(rotation, translation)[0] @ torch.linalg.inv(about)
        return projector(motion @ views)

    true_rotation = torch.tensor([3.0, -3.0, 2.0], **f64)
    true_rotation *= math.radians(5.0) / true_rotation.norm()
    true_translation = torch.tensor([6.0, -6.0, 5.0], **f64)
    true_translation *= 10.0 / true_translation.norm()
    with torch.no_grad():
        target = drrs(true_rotation, true_translation)

    rotation = torch.zeros(3, **f64, requires_grad=True)
    translation = torch.zeros(3, **f64, requires_grad=True)
    optimiser = torch.optim.Adam([{"params": [rotation], "lr": math.radians(0.5)},
                                  {"params": [translation], "lr": 1.0}])
    schedule = torch.optim.lr_scheduler.ExponentialLR(optimiser, gamma=0.97)
    losses = []
    for step in range(a.steps):
        optimiser.zero_grad()
        loss = 1 - similarity(drrs(rotation, translation), target).mean()
        loss.backward()
        optimiser.step()
        schedule.step()
        losses.append(loss.item())
        if step % 25 == 0 or step == a.steps - 1:
            r = math.degrees(float((rotation - true_rotation).norm()))
            t = float((translation - true_translation).norm())
            print(f"step {step:4d}  loss {losses[-1]:.3e}  rotation off {r:.3f} deg  "
                  f"translation off {t:.3f} mm")

    if a.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        with torch.no_grad():
            final = drrs(rotation, translation)[:, 0].numpy()
        fig, ax = plt.subplots(1, 3, figsize=(12, 4))
        ax[0].semilogy(losses)
        ax[0].set(title="1 - NCC", xlabel="step")
        for k, name in enumerate(("AP", "lateral")):
            ax[k + 1].imshow(target[k, 0].numpy(), cmap="gray")
            ax[k + 1].contour(final[k], levels=6, colors="tab:orange", linewidths=0.6)
            ax[k + 1].set(title=f"{name}: target, final DRR's contours")
            ax[k + 1].axis("off")
        fig.tight_layout()
        fig.savefig(a.plot, dpi=120)
        print(f"saved {a.plot}")


if __name__ == "__main__":
    main()
