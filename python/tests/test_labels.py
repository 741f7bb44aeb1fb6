"""Projected masks of a label map: label_drr's channels, each structure's, and each mask's DRR."""

import numpy as np
import pytest

import shellrt

GEOMETRY = dict(resolution=(24, 20), size=(200.0, 160.0), sad=400.0, sid=600.0, angles=2)


@pytest.fixture(scope="module")
def labels():
    z, y, x = np.mgrid[0:16, 0:20, 0:24]
    out = np.zeros((16, 20, 24), dtype=np.uint8)  # z, y, x
    out[(x - 12) ** 2 + (y - 10) ** 2 < 64] = 3
    out[((x - 12) ** 2 + (y - 10) ** 2 < 9) & (z > 3)] = 7
    return out


def volume(values):
    return shellrt.Volume(values, spacing=(1.5, 1.5, 2.0), origin=(-17.25, -14.25, -15.0))


def test_channels_are_every_label_and_every_structure_gives_the_same(labels):
    auto = shellrt.label_drr(volume(labels), **GEOMETRY)
    assert auto.images.shape == (2, 3, 20, 24) and auto.images.dtype == np.float32
    assert auto.labels == [0, 3, 7]
    assert "labels=[0, 3, 7]" in repr(auto)
    assert auto.images[:, 2].max() > 5.0  # the label-7 rod (6 voxels of 1.5 mm across) is crossed
    for structure in ("shell", "dda"):
        other = shellrt.label_drr(volume(labels), structure=structure, **GEOMETRY)
        assert other.structure == structure
        assert np.array_equal(other.images, auto.images)  # bit for bit
    kdrope = shellrt.label_drr(volume(labels), structure="kdrope", **GEOMETRY)
    np.testing.assert_allclose(kdrope.images, auto.images, rtol=1e-5, atol=1e-4)


def test_a_channel_is_the_drr_of_its_binary_mask(labels):
    auto = shellrt.label_drr(volume(labels), label_values=[7, 3], **GEOMETRY)
    assert auto.labels == [7, 3]
    for channel, label in enumerate(auto.labels):
        mask = (labels == label).astype(np.float32)
        drr = shellrt.drr(volume(mask), hu_conversion="none", structure="dda", **GEOMETRY)
        np.testing.assert_allclose(auto.images[:, channel], drr.images, rtol=1e-5, atol=1e-4)


def test_refusals(labels):
    with pytest.raises(ValueError, match=r"label 5 is not in the label map \(its labels: 0, 3, 7\)"):
        shellrt.label_drr(volume(labels), label_values=[5], **GEOMETRY)
    with pytest.raises(ValueError, match="label 3 is chosen twice"):
        shellrt.label_drr(volume(labels), label_values=[3, 3], **GEOMETRY)
    fractional = labels.astype(np.float32)
    fractional[0, 0, 0] = 0.5
    with pytest.raises(ValueError, match="not a label"):
        shellrt.label_drr(volume(fractional), **GEOMETRY)
    with pytest.raises(TypeError, match="label_drr takes a shellrt.Volume"):
        shellrt.label_drr(labels, **GEOMETRY)
    with pytest.raises(TypeError, match="unknown view keyword"):
        shellrt.label_drr(volume(labels), tolerance=0.01)


def ct_of(labels):
    """A noisy CT in HU over the labels: air, soft tissue, bone."""
    rng = np.random.default_rng(3)
    hu = np.choose(np.searchsorted([3, 7], labels, side="right"), [-1000.0, 40.0, 900.0])
    return (hu + rng.normal(0.0, 20.0, labels.shape)).astype(np.int16)


def test_per_label_drrs_are_each_labels_masked_drr_and_sum_to_the_drr(labels):
    ct = ct_of(labels)
    per_label = shellrt.label_drr(volume(labels), density=volume(ct), **GEOMETRY)
    assert per_label.images.shape == (2, 3, 20, 24)
    assert "line integral through its label's voxels" in per_label.note
    whole = shellrt.drr(volume(ct), structure="dda", **GEOMETRY)
    np.testing.assert_allclose(per_label.images.sum(axis=1), whole.images, rtol=2e-5, atol=1e-4)
    # Each channel is the DRR of the attenuation (clamped at 0 below air, as drr converts HU)
    # with every other label's voxels cleared.
    mu = np.maximum(0.0, shellrt.MU_WATER * (1.0 + ct.astype(np.float64) / 1000.0))
    for channel, label in enumerate(per_label.labels):
        masked = np.where(labels == label, mu, 0.0).astype(np.float32)
        drr = shellrt.drr(volume(masked), hu_conversion="none", structure="dda", **GEOMETRY)
        np.testing.assert_allclose(per_label.images[:, channel], drr.images, rtol=2e-5,
                                   atol=1e-5)
    assert per_label.images[:, 2].max() > 0.1  # the bone rod is crossed
    for structure in ("shell", "dda"):
        other = shellrt.label_drr(volume(labels), density=volume(ct), structure=structure,
                                  **GEOMETRY)
        np.testing.assert_allclose(other.images, per_label.images, rtol=2e-5, atol=1e-5)


def test_per_label_drrs_refuse_another_grid(labels):
    ct = shellrt.Volume(ct_of(labels), spacing=(1.5, 1.5, 2.5), origin=(-17.25, -14.25, -15.0))
    with pytest.raises(ValueError, match=r"the label map's grid \(24x20x16 voxels of 1.5x1.5x2 mm"):
        shellrt.label_drr(volume(labels), density=ct, **GEOMETRY)
    with pytest.raises(TypeError, match="density is a shellrt.Volume"):
        shellrt.label_drr(volume(labels), density=ct_of(labels), **GEOMETRY)
