"""shellrt.torch: gradcheck of the volume, ray and pose gradients in double, the adjoint test, a
registration that recovers a known pose of the head CT, and the errors."""

import math

import numpy as np
import pytest

torch = pytest.importorskip("torch")

import shellrt  # noqa: E402
from shellrt.torch import Projector, back_project, detector_rays, project, rigid_pose  # noqa: E402

SPACING = (1.5, 1.25, 2.0)
ORIGIN = (-9.0, -7.0, -6.0)


def noisy_volume(seed=0, shape=(7, 9, 11)):
    """Every voxel a different multiple of 1/16: exact in float32, so that a volume moved by a
    dyadic step is the same volume the operator holds."""
    g = torch.Generator().manual_seed(seed)
    return torch.randint(0, 64, shape, generator=g).to(torch.float64) / 16


def random_rays(n, seed=1, inside=False):
    """Rays through the volume of noisy_volume (world box about [-9, 7] x [-7, 4] x [-6, 8])."""
    g = torch.Generator().manual_seed(seed)
    low = torch.tensor([-9.0, -7.0, -6.0])
    high = torch.tensor([6.0, 3.0, 7.0])
    target = low + (high - low) * torch.rand(n, 3, generator=g, dtype=torch.float64)
    if inside:
        origin = low + (high - low) * torch.rand(n, 3, generator=g, dtype=torch.float64)
        direction = torch.randn(n, 3, generator=g, dtype=torch.float64) * 4
        t_max = 0.5 + torch.rand(n, 1, generator=g, dtype=torch.float64)
    else:
        origin = target + 40 * torch.nn.functional.normalize(
            torch.randn(n, 3, generator=g, dtype=torch.float64), dim=-1
        )
        direction = 2 * (target - origin)
        t_max = torch.ones(n, 1, dtype=torch.float64)
    return torch.cat([origin, direction, torch.zeros(n, 1, dtype=torch.float64), t_max], -1)


def test_values_equal_shellrt_trace():
    volume = noisy_volume()
    rays = random_rays(50)
    ours = project(volume, rays, SPACING, ORIGIN)
    rays32 = rays.numpy().astype(np.float32)
    # trace takes float rays: compare on the float-rounded rays.
    again = project(volume, torch.from_numpy(rays32.astype(np.float64)), SPACING, ORIGIN)
    traced = shellrt.trace(shellrt.Volume(volume.numpy(), SPACING, ORIGIN), rays32,
                           structure="dda", hu_conversion="none")
    assert ours.shape == (50,)
    np.testing.assert_allclose(again.numpy(), traced, rtol=2e-6, atol=1e-5)


@pytest.mark.parametrize("inside", [False, True])
def test_ray_gradients_pass_gradcheck(inside):
    volume = noisy_volume()
    rays = random_rays(12, seed=3, inside=inside).requires_grad_()
    assert torch.autograd.gradcheck(lambda r: project(volume, r, SPACING, ORIGIN), (rays,),
                                    eps=1e-6, atol=1e-6, rtol=1e-5)


def test_volume_gradient_passes_gradcheck():
    volume = noisy_volume(shape=(3, 4, 5)).requires_grad_()
    rays = random_rays(30, seed=4)
    rays[:, :3] *= 0.5  # closer, so that they cross the smaller volume
    origin = (-3.0, -2.5, -2.0)
    # The integral is linear in the volume: a step of 1/64 is exact in float32.
    assert torch.autograd.gradcheck(lambda v: project(v, rays, SPACING, origin), (volume,),
                                    eps=1 / 64, atol=1e-9, rtol=1e-9)


def test_pose_gradients_pass_gradcheck():
    volume = noisy_volume()
    base = rigid_pose(torch.tensor([0.0, 0.0, 0.0]), torch.tensor([0.0, 0.0, -40.0]))
    projector = Projector(volume, SPACING, ORIGIN, sdd=80.0, rows=4, cols=5, delx=3.1)

    def drr(rotation, translation):
        return projector(rigid_pose(rotation, translation) @ base.to(torch.float64))

    rotation = torch.tensor([[0.11, -0.07, 0.05]], dtype=torch.float64, requires_grad=True)
    translation = torch.tensor([[0.3, -0.4, 0.2]], dtype=torch.float64, requires_grad=True)
    assert drr(rotation, translation).shape == (1, 1, 4, 5)
    assert torch.autograd.gradcheck(drr, (rotation, translation), eps=1e-6, atol=1e-5,
                                    rtol=1e-4)


def test_detector_distance_and_pixel_size_gradients_pass_gradcheck():
    volume = noisy_volume()
    pose = rigid_pose(torch.tensor([0.1, -0.05, 0.02], dtype=torch.float64),
                      torch.tensor([0.0, 0.0, -40.0], dtype=torch.float64))

    def drr(sdd, delx):
        return project(volume, detector_rays(pose, sdd, 4, 5, delx), SPACING, ORIGIN)

    sdd = torch.tensor(80.0, dtype=torch.float64, requires_grad=True)
    delx = torch.tensor(3.1, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(drr, (sdd, delx), eps=1e-6, atol=1e-5, rtol=1e-4)


def test_back_projection_is_the_adjoint():
    volume = noisy_volume(seed=7)
    rays = torch.cat([random_rays(200, seed=8), random_rays(100, seed=9, inside=True)])
    y = torch.randn(300, dtype=torch.float64, generator=torch.Generator().manual_seed(2))
    ax = project(volume, rays, SPACING, ORIGIN)
    aty = back_project(rays, y, volume.shape, SPACING, ORIGIN)
    left, right = float((ax * y).sum()), float((volume * aty).sum())
    scale = float((ax * y).abs().sum())
    assert abs(left - right) <= 1e-12 * scale
    # The autograd path gives the same back projection.
    v = volume.clone().requires_grad_()
    project(v, rays, SPACING, ORIGIN).backward(y)
    torch.testing.assert_close(v.grad, aty, rtol=1e-12, atol=1e-12)


def test_a_batch_of_volumes_is_each_volume_on_its_own_rays():
    volumes = torch.stack([noisy_volume(seed=1), noisy_volume(seed=2)]).requires_grad_()
    rays = torch.stack([random_rays(20, seed=5), random_rays(20, seed=6)]).requires_grad_()
    batched = project(volumes, rays, SPACING, ORIGIN)
    assert batched.shape == (2, 20)
    weights = torch.randn(2, 20, dtype=torch.float64)
    (batched * weights).sum().backward()
    for b in range(2):
        v = volumes.detach()[b].clone().requires_grad_()
        r = rays.detach()[b].clone().requires_grad_()
        one = project(v, r, SPACING, ORIGIN)
        torch.testing.assert_close(one, batched[b].detach())
        (one * weights[b]).sum().backward()
        torch.testing.assert_close(v.grad, volumes.grad[b])
        torch.testing.assert_close(r.grad, rays.grad[b])
    with pytest.raises(ValueError, match="batch of 2 volumes"):
        project(volumes, random_rays(3), SPACING, ORIGIN)


def test_bad_input_is_refused_in_one_line():
    volume = noisy_volume()
    with pytest.raises(ValueError, match="8 numbers"):
        project(volume, torch.zeros(3, 6, dtype=torch.float64), SPACING, ORIGIN)
    with pytest.raises(ValueError, match="3-D"):
        project(volume[0], random_rays(2), SPACING, ORIGIN)
    with pytest.raises(ValueError, match="weights for"):
        back_project(random_rays(3), torch.ones(2), volume.shape, SPACING, ORIGIN)
    with pytest.raises(ValueError, match="invalid"):
        project(volume, torch.full((1, 8), float("nan"), dtype=torch.float64), SPACING, ORIGIN)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")
def test_cuda_tensors_come_back_on_their_device():
    """A CUDA volume is walked on the OpenCL GPU, in float; results and gradients come back to
    the tensors' device."""
    volume = noisy_volume().cuda().requires_grad_()
    rays = random_rays(20).cuda()
    out = project(volume, rays, SPACING, ORIGIN)
    assert out.device == rays.device
    out.sum().backward()
    assert volume.grad.device == volume.device
    host = noisy_volume().requires_grad_()
    expected = project(host, rays.cpu(), SPACING, ORIGIN)
    expected.sum().backward()
    torch.testing.assert_close(out.cpu(), expected.detach(), rtol=1e-5, atol=1e-4)
    torch.testing.assert_close(volume.grad.cpu(), host.grad, rtol=1e-5, atol=1e-5)


OPENCL = [str(d["index"]) for d in shellrt.devices()]


@pytest.mark.skipif(not OPENCL, reason="no OpenCL device")
def test_opencl_walks_equal_the_hosts_to_float_rounding():
    """The walks on an OpenCL device (PoCL's CPU device in CI): images, pose gradients and the
    adjoint as the host's double walks give them, to float rounding."""
    volume = noisy_volume(seed=4)
    pose = rigid_pose(torch.tensor([[0.05, -0.04, 0.02]], dtype=torch.float64),
                      torch.tensor([[-1.0, -1.5, -40.0]], dtype=torch.float64))
    kwargs = dict(sdd=80.0, rows=9, cols=11, delx=1.7)
    images, gradients = [], []
    for device in (None, OPENCL[0]):
        projector = Projector(volume, SPACING, ORIGIN, opencl=device, **kwargs)
        assert (projector.device is None) == (device is None)
        p = pose.clone().requires_grad_()
        drr = projector(p)
        drr.square().sum().backward()
        images.append(drr.detach())
        gradients.append(p.grad)
        if device is not None:
            timing = projector.last_timing()
            assert timing["kernel_s"] > 0
            # A pose that needs no gradient: the device's integrals kernel alone.
            torch.testing.assert_close(projector(pose), drr.detach(), rtol=1e-6, atol=1e-5)
    assert float(images[0].abs().max()) > 1
    torch.testing.assert_close(images[1], images[0], rtol=1e-5, atol=1e-4)
    torch.testing.assert_close(gradients[1], gradients[0], rtol=1e-3, atol=1e-3)
    rays = torch.cat([random_rays(200, seed=8), random_rays(100, seed=9, inside=True)])
    y = torch.randn(300, dtype=torch.float64, generator=torch.Generator().manual_seed(3))
    adjoints = []
    for device in (None, OPENCL[0]):
        v = volume.clone().requires_grad_()
        project(v, rays, SPACING, ORIGIN, opencl=device).backward(y)
        adjoints.append(v.grad)
    assert adjoints[1].dtype == torch.float64
    # The device walks the rays rounded to float in index space and sums terms of both signs:
    # per voxel, errors within float rounding of the terms' magnitudes plus, for each ray through
    # it, its chord's rounding: a few float ulps of the ray's reach (its origin's distance from
    # voxel [0, 0, 0] plus the grid's diagonal, mm, some 60 for these rays) times its weight.
    magnitude = back_project(rays, y.abs(), volume.shape, SPACING, ORIGIN)
    assert float(magnitude.max()) > 1
    diagonal = float(torch.tensor([n * h for n, h in zip(volume.shape[::-1], SPACING)]).norm())
    reach = (rays[:, :3] - torch.tensor(ORIGIN, dtype=torch.float64)).norm(dim=1) + diagonal
    one = torch.ones(1, dtype=torch.float64)
    chords = sum(float(abs(y[r]) * reach[r]) *
                 (back_project(rays[r:r + 1], one, volume.shape, SPACING, ORIGIN) > 0)
                 for r in range(len(rays)))
    bound = 1e-5 * magnitude + 4 * 2.0**-23 * chords
    assert bool(((adjoints[1] - adjoints[0]).abs() <= bound).all())
    with pytest.raises(ValueError, match="opencl must name"):
        project(volume, rays, SPACING, ORIGIN, opencl="")
    with pytest.raises(RuntimeError, match="OpenCL"):
        project(volume, rays, SPACING, ORIGIN, opencl="no such device")


def ncc(a, b):
    a = a - a.mean(dim=(-2, -1), keepdim=True)
    b = b - b.mean(dim=(-2, -1), keepdim=True)
    return (a * b).sum(dim=(-2, -1)) / (a.norm(dim=(-2, -1)) * b.norm(dim=(-2, -1)))


def head_views(volume):
    """Two orthogonal views (AP and lateral) of the head CT about its centre: source 600 mm and
    detector 900 mm from the source."""
    z, y, x = volume.array.shape
    centre = torch.tensor(
        [volume.origin[a] + volume.spacing[a] * (n - 1) / 2 for a, n in enumerate((x, y, z))],
        dtype=torch.float64,
    )
    poses = []
    for axis_angle in ([math.pi / 2, 0.0, 0.0], [0.0, math.pi / 2, 0.0]):
        rotate = rigid_pose(torch.tensor(axis_angle, dtype=torch.float64),
                            torch.zeros(3, dtype=torch.float64))[0]
        back = rigid_pose(torch.zeros(3, dtype=torch.float64),
                          torch.tensor([0.0, 0.0, -600.0], dtype=torch.float64))[0]
        to_centre = rigid_pose(torch.zeros(3, dtype=torch.float64), centre)[0]
        poses.append(to_centre @ rotate @ back)
    return torch.stack(poses), centre


def test_registration_recovers_a_known_pose_of_the_head_ct(head_ct):
    ct = shellrt.read_volume(head_ct)
    mu = np.clip((ct.array.astype(np.float32) + 1000) / 1000, 0, None) * shellrt.MU_WATER
    projector = Projector(mu, ct.spacing, ct.origin, sdd=900.0, rows=48, cols=48, delx=7.0)
    views, centre = head_views(ct)
    about = rigid_pose(torch.zeros(3, dtype=torch.float64), centre)[0]

    def moved(rotation, translation):
        motion = about @ rigid_pose(rotation, translation)[0] @ torch.linalg.inv(about)
        return motion @ views

    true_rotation = torch.tensor([3.0, -3.0, 2.0], dtype=torch.float64)
    true_rotation *= math.radians(5.0) / true_rotation.norm()
    true_translation = torch.tensor([6.0, -6.0, 5.0], dtype=torch.float64)
    true_translation *= 10.0 / true_translation.norm()
    target = projector(moved(true_rotation, true_translation))

    rotation = torch.zeros(3, dtype=torch.float64, requires_grad=True)
    translation = torch.zeros(3, dtype=torch.float64, requires_grad=True)
    optimiser = torch.optim.Adam([{"params": [rotation], "lr": math.radians(0.5)},
                                  {"params": [translation], "lr": 1.0}])
    schedule = torch.optim.lr_scheduler.ExponentialLR(optimiser, gamma=0.97)
    for _ in range(150):
        optimiser.zero_grad()
        loss = 1 - ncc(projector(moved(rotation, translation)), target).mean()
        loss.backward()
        optimiser.step()
        schedule.step()
    rotation_error = math.degrees(float((rotation - true_rotation).norm()))
    translation_error = float((translation - true_translation).norm())
    print(f"registration: rotation off by {rotation_error:.4f} deg, translation by {translation_error:.4f} mm")
    assert rotation_error < 0.5, f"rotation off by {rotation_error:.3f} degrees"
    assert translation_error < 0.5, f"translation off by {translation_error:.3f} mm"
