"""Property tests of the viewpoint convention (drwlc.geometry)."""

import json
import math

import numpy as np
import pytest
import torch

from drwlc.core.errors import InputError
from drwlc.formats.transforms_json import Frame, Transforms, read_transforms, write_transforms
from drwlc.geometry.intrinsics import Intrinsics
from drwlc.geometry.pose6d import (
    Rt_to_c2w,
    Rt_to_pose,
    c2w_to_Rt,
    pixel_ray,
    pose_to_Rt,
    project,
    rotation_error_deg,
    so3_exp,
)
from drwlc.geometry.viewpoint import (
    angle_error,
    c2w_to_viewpoint,
    camera_position,
    look_at_c2w,
    rig_viewpoints,
    viewpoint_to_c2w,
)

RNG = np.random.default_rng(0)
THETA = RNG.uniform(0, 360, 500)
PHI = RNG.uniform(0, 90, 500)
GAMMA = RNG.uniform(0.2, 5, 500)


def test_c2w_is_a_rigid_look_at_camera():
    c2w = viewpoint_to_c2w(THETA, PHI, GAMMA)
    rot = c2w[:, :3, :3]
    assert np.allclose(rot.transpose(0, 2, 1) @ rot, np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(rot), 1.0)
    # The camera looks down its -z axis at the origin.
    forward = -rot[:, :, 2]
    to_origin = -c2w[:, :3, 3] / GAMMA[:, None]
    assert np.allclose(forward, to_origin, atol=1e-12)
    assert np.allclose(c2w[:, :3, 3], camera_position(THETA, PHI, GAMMA))


def test_round_trip_viewpoint_c2w_viewpoint():
    theta, phi, gamma = c2w_to_viewpoint(viewpoint_to_c2w(THETA, PHI, GAMMA))
    assert np.all(angle_error(theta, THETA) < 1e-9)
    assert np.allclose(phi, PHI, atol=1e-9)
    assert np.allclose(gamma, GAMMA)


def test_round_trip_c2w_viewpoint_c2w():
    c2w = viewpoint_to_c2w(THETA, PHI, GAMMA)
    assert np.allclose(viewpoint_to_c2w(*c2w_to_viewpoint(c2w)), c2w, atol=1e-9)


def test_azimuth_and_elevation_directions():
    # theta measured from +x toward +y, phi from the xy plane toward +z.
    assert np.allclose(camera_position(0.0, 0.0, 2.0), [2, 0, 0])
    assert np.allclose(camera_position(90.0, 0.0, 2.0), [0, 2, 0], atol=1e-12)
    assert np.allclose(camera_position(0.0, 90.0, 2.0), [0, 0, 2], atol=1e-12)
    # At the horizon image up is world +z.
    assert np.allclose(viewpoint_to_c2w(33.0, 0.0, 1.0)[:3, 1], [0, 0, 1], atol=1e-12)


def test_wrap_around_at_0_and_360():
    assert angle_error(359.0, 1.0) == pytest.approx(2.0)
    assert angle_error(1.0, 359.0) == pytest.approx(2.0)
    assert angle_error(0.0, 360.0) == pytest.approx(0.0)
    assert angle_error(720.5, 0.0) == pytest.approx(0.5)
    assert angle_error(10.0, 190.0) == pytest.approx(180.0)
    d = angle_error(THETA, THETA[::-1])
    assert np.all((d >= 0) & (d <= 180))
    assert angle_error(50.0, 20.0, periodic=False) == pytest.approx(30.0)
    # theta = 360 is the same camera as theta = 0 and reads back as 0.
    assert np.allclose(viewpoint_to_c2w(360.0, 30.0, 1.0), viewpoint_to_c2w(0.0, 30.0, 1.0), atol=1e-12)
    theta, _, _ = c2w_to_viewpoint(viewpoint_to_c2w(359.9999, 10.0, 1.0))
    assert 0 <= theta < 360 and angle_error(theta, 359.9999) < 1e-6


@pytest.mark.parametrize("phi", [0.0, 90.0])
def test_elevation_extremes_are_finite_with_a_defined_up(phi):
    c2w = viewpoint_to_c2w(THETA, np.full_like(THETA, phi), GAMMA)
    assert np.all(np.isfinite(c2w))
    up = c2w[:, :3, 1]
    assert np.allclose(np.linalg.norm(up, axis=1), 1.0)
    theta, phi_back, _ = c2w_to_viewpoint(c2w)
    assert np.all(np.isfinite(theta)) and np.allclose(phi_back, phi, atol=1e-6)
    # At the pole theta is the roll of the top view, so it still reads back.
    assert np.all(angle_error(theta, THETA) < 1e-6)


def test_pole_is_continuous_with_nearby_elevations():
    a = viewpoint_to_c2w(40.0, 90.0, 1.0)
    b = viewpoint_to_c2w(40.0, 89.999, 1.0)
    assert np.abs(a - b).max() < 1e-4


def test_torch_path_matches_numpy_and_is_differentiable():
    t = torch.tensor(THETA[:20], requires_grad=True)
    p = torch.tensor(PHI[:20], requires_grad=True)
    g = torch.tensor(GAMMA[:20])
    c2w = viewpoint_to_c2w(t, p, g)
    assert np.allclose(c2w.detach().numpy(), viewpoint_to_c2w(THETA[:20], PHI[:20], GAMMA[:20]))
    c2w[..., :3, 3].sum().backward()
    assert torch.all(torch.isfinite(t.grad)) and torch.all(torch.isfinite(p.grad))
    assert t.grad.abs().sum() > 0


def test_look_at_matches_viewpoint_and_handles_straight_down():
    c2w = viewpoint_to_c2w(123.0, 45.0, 2.0)
    assert np.allclose(look_at_c2w(c2w[:3, 3], [0, 0, 0]), c2w, atol=1e-12)
    down = look_at_c2w([0, 0, 3], [0, 0, 0])
    assert np.all(np.isfinite(down)) and np.allclose(-down[:3, 2], [0, 0, -1])


def test_rig_has_52_views_as_the_paper():
    vp = rig_viewpoints(1.3)
    assert vp.shape == (52, 3)
    for phi in (0.0, 30.0, 60.0):
        loop = vp[vp[:, 1] == phi]
        assert len(loop) == 16
        assert np.allclose(np.diff(loop[:, 0]), 22.5)
    top = vp[vp[:, 1] == 90.0]
    assert len(top) == 4 and np.allclose(np.diff(top[:, 0]), 90.0)
    assert np.allclose(vp[:, 2], 1.3)


def _write_capture(tmp_path, frames, fov=0.7):
    (tmp_path / "images").mkdir(exist_ok=True)
    doc = {"camera_angle_x": fov, "frames": frames}
    (tmp_path / "transforms.json").write_text(json.dumps(doc))
    return tmp_path / "transforms.json"


def test_transforms_json_round_trip(tmp_path):
    c2ws = viewpoint_to_c2w(THETA[:5], PHI[:5], GAMMA[:5])
    for i in range(5):
        (tmp_path / f"{i}.png").write_bytes(b"x")
    tr = Transforms(math.radians(40.0), [Frame(f"{i}.png", c) for i, c in enumerate(c2ws)])
    write_transforms(tmp_path / "transforms.json", tr)
    back = read_transforms(tmp_path / "transforms.json")
    assert back.fov_deg == pytest.approx(40.0)
    assert np.allclose(back.c2w(), c2ws)
    doc = json.loads((tmp_path / "transforms.json").read_text())
    assert doc["frames"][0]["theta"] == pytest.approx(THETA[0])
    assert doc["frames"][0]["phi"] == pytest.approx(PHI[0])


def test_reader_accepts_extensionless_paths_and_3x4(tmp_path):
    (tmp_path / "a.png").write_bytes(b"x")
    m = viewpoint_to_c2w(10.0, 20.0, 1.0)[:3].tolist()
    tr = read_transforms(_write_capture(tmp_path, [{"file_path": "a", "transform_matrix": m}]))
    assert tr.frames[0].file_path == "a.png" and tr.frames[0].c2w.shape == (4, 4)


@pytest.mark.parametrize("frames, fov, message", [
    ([{"file_path": "a.png"}], 0.7, "missing transform_matrix"),
    ([{"file_path": "a.png", "transform_matrix": (2 * np.eye(4)).tolist()}], 0.7, "not a rotation"),
    ([{"file_path": "a.png", "transform_matrix": np.diag([1, 1, -1, 1]).tolist()}], 0.7, "not a rotation"),
    ([{"file_path": "missing.png", "transform_matrix": np.eye(4).tolist()}], 0.7, "not found"),
    ([{"file_path": "a.png", "transform_matrix": np.eye(4).tolist()}], 4.0, "camera_angle_x"),
    ([], 0.7, "frames"),
])
def test_reader_rejects_bad_transforms(tmp_path, frames, fov, message):
    (tmp_path / "a.png").write_bytes(b"x")
    with pytest.raises(InputError, match=message) as e:
        read_transforms(_write_capture(tmp_path, frames, fov))
    assert "transforms.json" in str(e.value) and "\n" not in str(e.value)


def test_reader_rejects_unparsable_json(tmp_path):
    (tmp_path / "transforms.json").write_text("{not json")
    with pytest.raises(InputError, match="does not parse"):
        read_transforms(tmp_path / "transforms.json")


# ---- full 6-DoF pose (R, t) ----------------------------------------------------------------

INTR = Intrinsics(width=160, height=120, fx=150.0, fy=140.0, cx=83.0, cy=57.5)


def _random_poses(n=300, seed=1):
    rng = np.random.default_rng(seed)
    return (rng.uniform(0, 360, n), rng.uniform(0, 89, n), rng.uniform(0.5, 3.0, n), rng.uniform(-60, 60, n),
            rng.uniform(5, 155, n), rng.uniform(5, 115, n))


def test_6dof_round_trip_pose_Rt_pose():
    theta, phi, gamma, roll, u, v = _random_poses()
    r, t = pose_to_Rt(theta, phi, gamma, roll, u, v, INTR)
    assert np.allclose(np.swapaxes(r, -1, -2) @ r, np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(r), 1.0)
    back = Rt_to_pose(r, t, INTR)
    assert np.all(angle_error(back["theta"], theta) < 1e-7)
    for key, want in (("phi", phi), ("gamma", gamma), ("roll", roll), ("u", u), ("v", v)):
        assert np.allclose(back[key], want, atol=1e-7), key


def test_6dof_round_trip_Rt_pose_Rt():
    rng = np.random.default_rng(2)
    r = so3_exp(rng.normal(size=(200, 3)))
    t = np.stack([rng.uniform(-0.3, 0.3, 200), rng.uniform(-0.3, 0.3, 200), rng.uniform(0.8, 3, 200)], -1)
    p = Rt_to_pose(r, t, INTR)
    r2, t2 = pose_to_Rt(p["theta"], p["phi"], p["gamma"], p["roll"], p["u"], p["v"], INTR)
    assert np.allclose(r2, r, atol=1e-9) and np.allclose(t2, t, atol=1e-12)


def test_centred_pose_is_the_look_at_camera_of_the_viewpoint():
    # An object at the principal point with no roll is seen exactly as viewpoint_to_c2w's camera.
    intr = Intrinsics.from_fov(128, 40.0)
    c2w = viewpoint_to_c2w(THETA, PHI, GAMMA)
    r, t = pose_to_Rt(THETA, PHI, GAMMA, 0.0, intr.cx, intr.cy, intr)
    assert np.allclose(Rt_to_c2w(r, t), c2w, atol=1e-9)
    assert np.allclose(t, np.stack([0 * GAMMA, 0 * GAMMA, GAMMA], -1), atol=1e-12)
    r2, t2 = c2w_to_Rt(c2w)
    assert np.allclose(r2, r, atol=1e-9) and np.allclose(t2, t, atol=1e-9)


def test_object_centre_projects_to_u_v_at_distance_gamma():
    theta, phi, gamma, roll, u, v = _random_poses(50)
    r, t = pose_to_Rt(theta, phi, gamma, roll, u, v, INTR)
    assert np.allclose(project(t, INTR), np.stack([u, v], -1), atol=1e-9)
    assert np.allclose(np.linalg.norm(t, axis=-1), gamma)
    # The camera centre, seen from the object, is at the viewpoint's position: off-centre
    # objects keep the viewpoint of the ray through their centre.
    cam_in_object = -(np.swapaxes(r, -1, -2) @ t[..., None])[..., 0]
    assert np.allclose(cam_in_object, camera_position(theta, phi, gamma), atol=1e-9)


def test_off_centre_object_of_a_turned_camera_keeps_its_viewpoint():
    # A look-at camera turned away from the object (the scenes set's construction): the
    # object's viewpoint from the conversion is the camera position in the object frame.
    eye = camera_position(40.0, 25.0, 1.4)
    target = np.array([0.1, -0.05, 0.08])
    c2w = look_at_c2w(eye, target)
    r, t = c2w_to_Rt(c2w)
    intr = Intrinsics.from_fov(128, 40.0)
    p = Rt_to_pose(r, t, intr)
    assert angle_error(float(p["theta"]), 40.0) < 1e-9 and abs(float(p["phi"]) - 25.0) < 1e-9
    assert abs(float(p["gamma"]) - 1.4) < 1e-12
    assert abs(float(p["u"]) - intr.cx) > 3 and abs(float(p["v"]) - intr.cy) > 1  # really off-centre


def test_at_the_pole_theta_becomes_roll():
    # Straight above, theta and roll turn the image about the same axis: roll folds into theta.
    r, t = pose_to_Rt(30.0, 90.0, 1.3, 12.0, 70.0, 50.0, INTR)
    p = Rt_to_pose(r, t, INTR)
    assert abs(float(p["roll"])) < 1e-9
    assert abs(float(p["phi"]) - 90.0) < 1e-9
    r2, t2 = pose_to_Rt(p["theta"], p["phi"], p["gamma"], p["roll"], p["u"], p["v"], INTR)
    assert np.allclose(r2, r, atol=1e-9) and np.allclose(t2, t, atol=1e-12)
    # A clockwise roll at the top view is the same turn as a larger azimuth.
    assert angle_error(float(p["theta"]), 42.0) < 1e-9


def test_roll_turns_the_image_clockwise():
    intr = Intrinsics.from_fov(128, 40.0)
    r0, t0 = pose_to_Rt(0.0, 0.0, 1.3, 0.0, intr.cx, intr.cy, intr)
    r1, t1 = pose_to_Rt(0.0, 0.0, 1.3, 90.0, intr.cx, intr.cy, intr)
    point = np.array([0.0, 0.0, 0.2])  # above the object's centre: up in the image (v smaller)
    p0 = project(r0 @ point + t0, intr)
    p1 = project(r1 @ point + t1, intr)
    assert p0[1] < intr.cy and abs(p0[0] - intr.cx) < 1e-9
    assert p1[0] > intr.cx and abs(p1[1] - intr.cy) < 1e-9  # up turned to the right: clockwise


def test_rotation_error_and_pixel_rays():
    rng = np.random.default_rng(3)
    r = so3_exp(rng.normal(size=(20, 3)))
    assert np.allclose(rotation_error_deg(r, r), 0.0, atol=1e-5)
    axis = np.array([0.0, 0.6, 0.8])
    assert np.allclose(rotation_error_deg(so3_exp(np.radians(7.0) * axis) @ r, r), 7.0)
    ray = pixel_ray(INTR.cx, INTR.cy, INTR)
    assert np.allclose(ray, [0, 0, 1])
    assert np.allclose(project(pixel_ray(10.0, 100.0, INTR) * 2.5, INTR), [10.0, 100.0])


def test_intrinsics_opencv_matrix_and_checks():
    k = INTR.opencv_matrix()
    assert k[0, 2] == INTR.cx - 0.5 and k[1, 2] == INTR.cy - 0.5 and k[0, 0] == INTR.fx
    half = INTR.scaled(0.5)
    assert (half.width, half.height, half.fx, half.cx) == (80, 60, 75.0, 41.5)
    with pytest.raises(InputError, match="fx"):
        Intrinsics(10, 10, -1.0, 1.0, 5.0, 5.0).check("camera.json")
    with pytest.raises(InputError, match="160x120"):
        INTR.check_image(128, 128, "camera.json")


def test_roll_of_one_pose_and_its_derivative():
    from drwlc.geometry.pose6d import roll_of

    rng = np.random.default_rng(7)
    for _ in range(20):
        args = (rng.uniform(0, 360), rng.uniform(0, 85), rng.uniform(0.5, 2), rng.uniform(-60, 60),
                *rng.uniform(10, 110, 2))
        r, t = pose_to_Rt(*args, INTR)
        roll, d = roll_of(r, t)
        assert np.degrees(roll) == pytest.approx(float(Rt_to_pose(r, t, INTR)["roll"]), abs=1e-7)
        for i in range(3):
            e = np.zeros(3)
            e[i] = 1e-6
            fd = (roll_of(so3_exp(e) @ r, t)[0] - roll_of(so3_exp(-e) @ r, t)[0]) / 2e-6
            assert d[i] == pytest.approx(fd, abs=1e-5)
    assert np.allclose(so3_exp(np.zeros(3)), np.eye(3))
    assert np.allclose(so3_exp(np.array([0.0, 0.0, np.pi / 2])) @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])


def test_pole_closeness_is_one_at_the_top_view_and_zero_at_a_side_view():
    from drwlc.geometry.pose6d import pole_closeness

    intr = Intrinsics.from_fov(64, 40.0)
    close = [pole_closeness(*pose_to_Rt(30.0, phi, 1.2, 7.0, 32.0, 32.0, intr)) for phi in (90.0, 60.0, 0.0)]
    assert close[0] == pytest.approx(1.0, abs=1e-9) and close[2] == pytest.approx(0.0, abs=1e-9)
    assert close[1] == pytest.approx(np.sin(np.radians(60.0)) ** 2, abs=1e-3)
