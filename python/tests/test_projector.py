"""shellrt.Projector: planned and built once, traced for other poses, held to its tolerance."""

import inspect

import numpy as np
import pytest

import shellrt

POSES = [dict(start_angle=a, resolution=(40, 32), size=(300.0, 240.0), sad=500.0, sid=800.0)
         for a in (13.0, 101.0, 250.0)]


def test_exact_projector_equals_drr_bit_for_bit(phantom):
    p = shellrt.Projector(phantom, resolution=(40, 32), size=(300.0, 240.0), sad=500.0,
                          sid=800.0)
    assert p.structure == "dda"
    assert p.regions == phantom.array.size
    assert p.build_s >= 0.0 and p.nbytes >= 4 * phantom.array.size
    for pose in POSES:
        got = p.drr(**pose)
        assert got.structure == "dda" and not got.measured and got.build_s == 0.0
        assert np.array_equal(got.images, shellrt.drr(phantom, **pose).images)
    # Keywords left out are the planning geometry's, one view at start_angle 0.
    assert np.array_equal(p.drr(start_angle=13.0).images, shellrt.drr(phantom, **POSES[0]).images)
    assert p.drr().images.shape == (1, 32, 40)
    three = p.drr(angles=3, start_angle=13.0, angle_step=44.0, exponential=True)
    assert three.images.shape == (3, 32, 40)
    assert np.all((three.images > 0.0) & (three.images <= 1.0))
    assert p.drr(resolution=8).images.shape == (1, 8, 8)


def test_lossy_projector_keeps_its_tolerance_on_poses_it_was_not_planned_on(phantom):
    tolerance = 0.01
    p = shellrt.Projector(phantom, tolerance=tolerance, structure="shell", samples_per_view=4096,
                          resolution=(40, 32), size=(300.0, 240.0), sad=500.0, sid=800.0)
    assert p.structure == "shell" and p.regions < phantom.array.size
    assert p.tolerance == tolerance
    for pose in POSES:
        got = p.drr(**pose)
        assert got.measured and got.body_rays > 0
        assert got.error_worst <= tolerance
        exact = shellrt.drr(phantom, structure="dda", **pose).images
        body = exact >= 0.1 * exact.max()
        assert np.max(np.abs(got.images - exact)[body] / exact[body]) <= tolerance


def test_projector_refuses_what_drr_refuses(phantom):
    with pytest.raises(TypeError, match="unknown view keyword 'angle'"):
        shellrt.Projector(phantom, angle=3)
    with pytest.raises(ValueError, match="unknown structure"):
        shellrt.Projector(phantom, structure="octree")
    with pytest.raises(ValueError, match="expected_drrs"):
        shellrt.Projector(phantom, expected_drrs=0)
    with pytest.raises(TypeError, match="Volume"):
        shellrt.Projector("ct.mha")
    p = shellrt.Projector(phantom, resolution=(8, 8))
    with pytest.raises(ValueError, match="sid"):
        p.drr(sad=900.0, sid=800.0)
    with pytest.raises(TypeError, match="unknown view keyword"):
        p.drr(tolerance=0.1)


def test_view_keywords_and_defaults_are_drrs():
    drr = inspect.signature(shellrt.drr).parameters
    for name, default in shellrt._GEOMETRY.items():
        assert drr[name].default == default, name
