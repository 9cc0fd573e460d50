"""Capture guidance (camcal.guide, camcal.capture.guidance) and the ``camcal guide`` command."""

import json
import warnings

import cv2
import numpy as np
import pytest

import camcal
from camcal.capture import Guidance, candidate_poses, guide
from camcal.capture.guidance import ENOUGH_SIGMA
from camcal.capture.information import cell_centres
from camcal.cli import main
from camcal.errors import InputError
from camcal.geometry import so3
from camcal.synth import in_image, observe, random_poses

T = camcal.targets.parse("chessboard:9x6:0.03")
SIZE = (640, 480)
TRUTH = camcal.Camera("opencv5", K=np.array([[500.0, 0, 319.5], [0, 500.0, 239.5], [0, 0, 1]]),
                      dist=[-0.2, 0.05, 0.0, 0.0, 0.0], image_size=SIZE)


def _calibrate(uv, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return camcal.calibrate([T.object_points] * len(uv), uv, SIZE, **kw)


def _central(seed: int, n: int):
    """``n`` near-fronto-parallel views in the middle of the image (as people start)."""
    return random_poses(TRUTH, T, n, seed=seed, tilt_deg=(3.0, 8.0), fill=(0.45, 0.55))


def _worst(res) -> float:
    """The calibration's own worst-case projection uncertainty on guide's grid."""
    d = float(np.median([np.linalg.norm(p.apply(T.object_points.mean(axis=0)))
                         for p in res.cam_from_board if p is not None]))
    px = cell_centres(SIZE)
    return max(float(np.nanmax(res.projection_uncertainty(px, x)[:, 0])) for x in (d, None))


@pytest.fixture(scope="module")
def start():
    poses = _central(1, 6)
    uv = observe(TRUTH, T.object_points, poses, noise_px=0.1, seed=2)
    return uv, _calibrate(uv)


def test_candidate_poses_keep_the_board_in_view():
    poses = candidate_poses(TRUTH, T)
    assert 100 < len(poses) < 1020
    x0, y0, x1, y1 = T.outline
    outline = np.array([[x0, y0, 0], [x1, y0, 0], [x1, y1, 0], [x0, y1, 0]], float)
    centre = np.array([(x0 + x1) / 2, (y0 + y1) / 2, 0.0])
    tilts = []
    for p in poses:
        assert in_image(TRUTH.project(T.object_points, p), SIZE, 10.0).all()
        assert in_image(TRUTH.project(outline, p), SIZE, 10.0).all()
        c = p.apply(centre)
        normal = p.R @ [0.0, 0.0, 1.0]
        tilts.append(np.degrees(np.arccos(min(1.0, abs(normal @ c) / np.linalg.norm(c)))))
    # the tilt is from facing the camera along the line of sight: 0, 25 or 50 degrees
    assert set(np.round(tilts).astype(int)) <= {0, 25, 50}
    assert {0, 25, 50} <= set(np.round(tilts).astype(int))
    with pytest.raises(InputError, match="tilts"):
        candidate_poses(TRUTH, T, tilts=(0, 95))
    assert candidate_poses(TRUTH, T, fills=(3.0,)) == []  # a board three times the image


def test_guide_plans_poses_that_lower_the_worst_case(start):
    uv, res = start
    g = guide(res, T, n=4)
    assert isinstance(g, Guidance) and len(g) == 4 and g.n_views == 6
    assert g.current == pytest.approx(_worst(res), rel=1e-3)
    pred = [s.predicted for s in g]
    assert pred[0] < g.current and np.all(np.diff(pred) < 0)  # a plan: each after the ones before
    assert all(0 < s.gain < 1 for s in g)
    for s in g:
        assert isinstance(s.pose, camcal.Pose)
        assert in_image(s.outline, SIZE).all() and s.outline.shape[1] == 2
        assert s.tilt_deg < 51 and "board centre at" in s.description
    # the prediction is what calibrating with that view gives: add the first pose's corners
    # (the current camera's projection) and calibrate again from the same start
    extra = res.camera.project(T.object_points, g[0].pose)
    res2 = _calibrate(uv + [extra], initial_camera=res.camera)
    assert g[0].predicted == pytest.approx(_worst(res2) * res.sigma / res2.sigma, rel=0.05)
    assert not g.is_enough and "not yet enough" in g.lines()[1]


def test_guided_views_beat_central_ones(start):
    """A small version of the simulated users: from the same start, three views where guide
    says (with placement error) give a smaller worst case and true error than three more
    central views."""
    uv, res = start
    rng = np.random.default_rng(4)
    guided, central = list(uv), list(uv)
    r_g = res
    for k, p in enumerate(_central(9, 3)):
        pose = guide(r_g, T, n=1)[0].pose
        dR = so3.exp(rng.normal(0, np.radians(5) / np.sqrt(3), 3))
        c = pose.apply(T.object_points.mean(axis=0))
        moved = camcal.Pose(dR @ pose.R, dR @ (pose.t - c) + c + rng.normal(0, 0.01, 3))
        if in_image(TRUTH.project(T.object_points, moved), SIZE, 5.0).all():
            pose = moved
        guided.append(observe(TRUTH, T.object_points, [pose], 0.1, seed=10 + k)[0])
        central.append(observe(TRUTH, T.object_points, [p], 0.1, seed=10 + k)[0])
        r_g = _calibrate(guided)
    r_c = _calibrate(central)
    assert _worst(r_g) < 0.5 * _worst(r_c)
    assert camcal.compare(r_g.camera, TRUTH).rms < 0.5 * camcal.compare(r_c.camera, TRUTH).rms


def test_enough_when_the_views_cover_the_image():
    poses = random_poses(TRUTH, T, 40, seed=5)
    uv = observe(TRUTH, T.object_points, poses, noise_px=0.1, seed=6)
    res = _calibrate(uv)
    g = guide(res, T, n=2)
    assert g.enough == pytest.approx(ENOUGH_SIGMA * res.sigma)
    loose = guide(res, T, n=2, enough=1.5 * g.current)
    assert loose.is_enough and "the views are enough" in loose.lines()[1]
    assert not guide(res, T, n=1, enough=0.5 * g.current).is_enough


def test_guide_from_views_and_a_camera(start):
    uv, res = start
    views = [(T.object_points, u) for u in uv]
    g = guide(views, T, n=2, camera=res.camera, image_size=SIZE, sigma=res.sigma)
    ref = guide(res, T, n=2)
    # the same camera, views and noise: the same plan (the poses fitted afresh, so not to the
    # digit)
    assert g.current == pytest.approx(ref.current, rel=0.02)
    np.testing.assert_allclose(g[0].pose.t, ref[0].pose.t, atol=1e-9)
    with pytest.raises(InputError, match="camera="):
        guide(views, T, image_size=SIZE)


def test_d_optimal_guidance(start):
    _, res = start
    g = guide(res, T, n=3, criterion="d-optimal")
    assert g.criterion == "d-optimal" and len(g) == 3
    assert all(s.gain > 0 for s in g)


def test_picture_and_section(start, tmp_path):
    _, res = start
    g = guide(res, T, n=3)
    out = tmp_path / "guide.png"
    img = g.picture(out)
    back = cv2.imread(str(out))
    assert back.shape == (480, 640, 3) and np.array_equal(back, img)
    assert out.read_bytes() == g.png()
    # the first suggestion is drawn (in red) along its outline
    o = np.round(g[0].outline).astype(int)
    assert np.mean([tuple(back[v, u]) != (255, 255, 255) for u, v in o]) > 0.8
    grey = np.full((480, 640), 90, np.uint8)
    on = g.picture(image=grey)
    assert on.shape == (480, 640, 3) and on[0, 0].tolist() == [90, 90, 90]
    with pytest.raises(InputError, match="640x480"):
        g.picture(image=np.zeros((10, 10), np.uint8))
    sec = g.section()
    assert sec["title"] == "Where to add views next"
    assert len(sec["suggestions"]) == 3 and sec["lines"] == g.lines()
    json.dumps(sec)  # JSON types only
    assert len(sec["suggestions"][0]["outlines_px"]["camera"]) == len(g[0].outline)


def test_rig_guidance_offers_poses_both_cameras_see():
    right = camcal.Camera("opencv5", K=TRUTH.K, dist=[-0.15, 0.03, 0, 0, 0], image_size=SIZE)
    right_from_left = camcal.Pose.from_rvec([0, 0.05, 0], [-0.1, 0, 0])
    poses = _central(3, 8)
    rng = np.random.default_rng(0)
    vl = [(T.object_points, TRUTH.project(T.object_points, p) + rng.normal(0, 0.1, (54, 2)))
          for p in poses]
    vr = []
    for p in poses:
        u = right.project(T.object_points, right_from_left @ p)
        vr.append((T.object_points, u + rng.normal(0, 0.1, u.shape))
                  if in_image(u, SIZE, 5).all() else None)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = camcal.calibrate_rig({"left": vl, "right": vr}, SIZE)
    g = guide(res, T, n=3)
    assert len(g) == 3
    assert all(set(s.outlines) <= {"left", "right"} and s.outlines for s in g)
    assert any(set(s.outlines) == {"left", "right"} for s in g)
    assert "seen by" in g[0].description
    for s in g:
        for name, o in s.outlines.items():
            assert in_image(o, SIZE).all(), name
    assert g.picture(camera="right").shape == (480, 640, 3)
    with pytest.raises(InputError, match="not one of"):
        g.picture(camera="middle")


@pytest.mark.parametrize("kw, match", [({"n": 0}, "n must"), ({"criterion": "x"}, "criterion"),
                                        ({"enough": -1.0}, "enough")])
def test_bad_arguments(start, kw, match):
    _, res = start
    with pytest.raises(InputError, match=match):
        guide(res, T, **kw)
    with pytest.raises(InputError):
        guide(res, "nonsense:1x1")


# --- the command -----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def files(tmp_path_factory, start):
    uv, res = start
    d = tmp_path_factory.mktemp("guide")
    cam = d / "camera.yaml"
    camcal.save_camera(res.camera, cam)
    dets = [camcal.Detection(source=f"view{k}.png", image_size=SIZE, ids=np.arange(T.n_points),
                             pixels=u, object_points=T.object_points, ok=True, target=T.spec)
            for k, u in enumerate(uv)]
    corners = d / "corners.json"
    camcal.save_corners(dets, corners)
    return d, cam, corners


def test_cli_guide_prints_and_draws(files, capsys):
    d, cam, corners = files
    pic = d / "next.png"
    assert main(["guide", str(cam), "--corners", str(corners), "-n", "3",
                 "--picture", str(pic)]) == 0
    out = capsys.readouterr().out
    assert "6 views so far" in out and "1. board centre at" in out and "3. " in out
    assert f"wrote the outlines to {pic}" in out
    assert cv2.imread(str(pic)).shape == (480, 640, 3)
    assert main(["guide", str(cam), "--corners", str(corners), "--json", "--no-picture"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert len(data["suggestions"]) == 5 and data["picture"] is None
    assert data["title"] == "Where to add views next"


def test_cli_guide_bad_input(files, capsys):
    d, cam, corners = files
    assert main(["guide", str(cam)]) == 2
    assert "--corners" in capsys.readouterr().err
    assert main(["guide", str(cam), "--corners", str(d / "missing.json")]) == 2
    assert "does not exist" in capsys.readouterr().err
    other = d / "other.yaml"
    camcal.save_camera(camcal.Camera("opencv5", K=TRUTH.K, dist=np.zeros(5),
                                     image_size=(320, 240)), other)
    assert main(["guide", str(other), "--corners", str(corners), "--no-picture"]) == 2
    assert "640x480" in capsys.readouterr().err
    assert main(["guide", str(cam), "--corners", str(corners), "--picture",
                 str(d / "nofolder" / "x.png")]) == 2
    assert not (d / "nofolder").exists()


def test_cli_guide_from_images(files, tmp_path, capsys):
    from camcal.synth import render

    _, cam, _ = files
    for k, p in enumerate(random_poses(TRUTH, T, 4, seed=21)):
        cv2.imwrite(str(tmp_path / f"view{k}.png"),
                    render(TRUTH, T, p, noise=1.0, seed=k, supersample=2).image)
    pic = tmp_path / "g.png"
    assert main(["guide", str(cam), str(tmp_path / "view*.png"), "--target", T.spec,
                 "--picture", str(pic), "--image", str(tmp_path / "view0.png"), "-n", "2"]) == 0
    out = capsys.readouterr().out
    assert "4 views so far" in out and "2. board centre at" in out
    assert cv2.imread(str(pic)).shape == (480, 640, 3)
    assert main(["guide", str(cam), str(tmp_path / "view*.png")]) == 2
    assert "--target" in capsys.readouterr().err
