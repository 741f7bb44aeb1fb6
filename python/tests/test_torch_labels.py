"""shellrt.torch's label projection: each label's chord lengths and their ray and pose gradients
against the density operator's over that label's mask (an independent walk: the 3D-DDA of a
float volume, not Shell over the label map), gradcheck through a pose, and the errors."""

import numpy as np
import pytest

torch = pytest.importorskip("torch")

import shellrt  # noqa: E402
from shellrt.torch import LabelProjector, project, project_labels, rigid_pose  # noqa: E402

from test_torch import ORIGIN, SPACING, random_rays  # noqa: E402


def label_map():
    """(7, 9, 11) labels 0, 3, 7 and 12: nested blocks and a one-voxel slab, so that rays cross
    label boundaries on every axis and runs of one label between others."""
    labels = torch.zeros((7, 9, 11), dtype=torch.int32)
    labels[1:6, 2:8, 2:10] = 3
    labels[2:5, 3:6, 1:7] = 7
    labels[:, 4, :] = 12
    return labels


def masks(labels, values):
    return [(labels == v).to(torch.float64) for v in values]


def test_lengths_equal_each_masks_integral():
    labels = label_map()
    rays = torch.cat([random_rays(150, seed=11), random_rays(80, seed=12, inside=True)])
    lengths = project_labels(labels, rays, SPACING, ORIGIN)
    assert lengths.shape == (230, 4)
    assert lengths.dtype == torch.float64
    for c, mask in enumerate(masks(labels, [0, 3, 7, 12])):
        expected = project(mask, rays, SPACING, ORIGIN)
        torch.testing.assert_close(lengths[:, c], expected, rtol=1e-12, atol=1e-9)
    assert float(lengths[:, 3].max()) > 0.5  # the slab is crossed
    # The channels sum to the chord through the grid.
    ones = project(torch.ones(labels.shape, dtype=torch.float64), rays, SPACING, ORIGIN)
    torch.testing.assert_close(lengths.sum(-1), ones, rtol=1e-12, atol=1e-9)


def test_ray_gradients_equal_each_masks():
    labels = label_map()
    rays = torch.cat([random_rays(100, seed=13), random_rays(60, seed=14, inside=True)])
    chosen = [12, 3]  # a subset, out of order: channel 0 is label 12
    weights = torch.randn(160, 2, dtype=torch.float64, generator=torch.Generator().manual_seed(4))
    ours = rays.clone().requires_grad_()
    (project_labels(labels, ours, SPACING, ORIGIN, label_values=chosen) * weights).sum().backward()
    theirs = rays.clone().requires_grad_()
    total = sum((project(m, theirs, SPACING, ORIGIN) * weights[:, c]).sum()
                for c, m in enumerate(masks(labels, chosen)))
    total.backward()
    assert float(theirs.grad.abs().max()) > 0.1
    torch.testing.assert_close(ours.grad, theirs.grad, rtol=1e-9, atol=1e-9)


def test_pose_gradients_pass_gradcheck():
    labels = label_map()
    base = rigid_pose(torch.tensor([0.0, 0.0, 0.0]), torch.tensor([0.0, 0.0, -40.0]))
    projector = LabelProjector(labels, SPACING, ORIGIN, sdd=80.0, rows=4, cols=5, delx=3.1)
    assert projector.label_values == [0, 3, 7, 12]
    assert 0 < projector.regions < labels.numel() // 10

    def masks_at(rotation, translation):
        return projector(rigid_pose(rotation, translation) @ base.to(torch.float64))

    rotation = torch.tensor([[0.11, -0.07, 0.05]], dtype=torch.float64, requires_grad=True)
    translation = torch.tensor([[0.3, -0.4, 0.2]], dtype=torch.float64, requires_grad=True)
    out = masks_at(rotation, translation)
    assert out.shape == (1, 4, 4, 5)
    assert float(out[0, 1:].sum()) > 1.0
    assert torch.autograd.gradcheck(masks_at, (rotation, translation), eps=1e-6, atol=1e-5,
                                    rtol=1e-4)


def test_bad_label_maps_are_refused_in_one_line():
    labels = label_map()
    rays = random_rays(3)
    with pytest.raises(TypeError, match="holds integers"):
        project_labels(labels.to(torch.float32), rays, SPACING, ORIGIN)
    with pytest.raises(ValueError, match="label 5 is not in the label map"):
        project_labels(labels, rays, SPACING, ORIGIN, label_values=[3, 5])
    with pytest.raises(ValueError, match="not a label"):
        project_labels(labels - 1, rays, SPACING, ORIGIN)
    with pytest.raises(ValueError, match="3-D"):
        project_labels(labels[0], rays, SPACING, ORIGIN)
    with pytest.raises(ValueError, match="8 numbers"):
        project_labels(labels, torch.zeros(2, 6, dtype=torch.float64), SPACING, ORIGIN)


OPENCL = [str(d["index"]) for d in shellrt.devices()]


@pytest.mark.skipif(not OPENCL, reason="no OpenCL device")
def test_opencl_lengths_equal_the_hosts_to_float_rounding():
    labels = label_map()
    rays = torch.cat([random_rays(100, seed=15), random_rays(50, seed=16, inside=True)])
    host = project_labels(labels, rays, SPACING, ORIGIN)
    for device in OPENCL:
        on_device = project_labels(labels, rays, SPACING, ORIGIN, opencl=device)
        np.testing.assert_allclose(on_device.numpy(), host.numpy(), rtol=1e-5, atol=1e-4)
        # Gradients walk on the host, in double, whatever the device.
        r = rays.clone().requires_grad_()
        project_labels(labels, r, SPACING, ORIGIN, opencl=device).sum().backward()
        h = rays.clone().requires_grad_()
        project_labels(labels, h, SPACING, ORIGIN).sum().backward()
        torch.testing.assert_close(r.grad, h.grad)
