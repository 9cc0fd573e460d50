"""The calibration report: metrics against independent computations, the page's content,
files and command line. The page in a real browser: tests/test_report_browser.py."""

from __future__ import annotations

import json
import re
import warnings
from pathlib import Path

import cv2
import numpy as np
import pytest

import camcal
from camcal.calibration.files import load_result
from camcal.cli import main
from camcal.detection import Detection, save_corners
from camcal.geometry import Pose
from camcal.report import json_details, metrics, write_report
from camcal.report.data import from_result
from camcal.synth import observe, random_poses, render
from camcal.targets import parse

SPEC = "chessboard:9x6:0.025"


def _truth(model: str = "opencv5") -> camcal.Camera:
    if model == "fisheye":
        return camcal.Camera("fisheye", K=[[300.0, 0, 319.5], [0, 300.0, 239.5], [0, 0, 1]],
                             dist=[0.02, -0.01, 0.003, -0.0005], image_size=(640, 480))
    return camcal.Camera("opencv5", K=[[620.0, 0, 322.0], [0, 618.0, 241.0], [0, 0, 1]],
                         dist=[-0.28, 0.09, 0.0012, -0.0008, -0.01], image_size=(640, 480))


def make_scene(model="opencv5", n_views=12, folder: Path | None = None, n_images=0, seed=0,
               noise=0.2, bad_corners=2, bad_view=True):
    """Synthetic views of a 9x6 board with known truth: ``bad_corners`` corners moved by 4 px
    and (``bad_view``) one view whose board is bent (every corner moved), so the report has
    rejected corners and a dropped view to show. The first ``n_images`` views are rendered
    and saved in ``folder`` (their detections name the files, for the thumbnails).

    Returns ``(result, detections, truth)``.
    """
    truth = _truth(model)
    target = parse(SPEC)
    poses = random_poses(truth, target, n_views, seed=seed)
    uvs = observe(truth, target.object_points, poses, noise_px=noise, seed=seed)
    rng = np.random.default_rng(seed + 1)
    for k in range(bad_corners):
        uvs[1 + k][5 + 7 * k] += [4.0, -3.0]
    if bad_view:
        uvs[-1] = uvs[-1] + rng.normal(0, 3.0, uvs[-1].shape)
    dets = []
    for i, uv in enumerate(uvs):
        src: str | int = i
        if folder is not None and i < n_images:
            img = render(truth, target, poses[i], blur_px=0.6, noise=2.0, seed=i).image
            src = str(folder / f"view{i:02d}.png")
            cv2.imwrite(src, img)
        dets.append(Detection(src, truth.image_size, ids=target.ids.copy(), pixels=uv,
                              object_points=target.object_points.copy(), ok=True, target=SPEC))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = camcal.calibrate([d.object_points for d in dets], [d.pixels for d in dets],
                               truth.image_size, model=model)
    return res, dets, truth


def make_rig(folder: Path | None = None, n_frames=10, seed=3, images=False):
    """Two opencv5 cameras 12 cm apart calibrated with ``camcal.calibrate_rig`` from noisy
    synthetic corners; frames 0 and 1 are seen by the left camera only. With ``images`` the
    views are rendered to ``folder`` (thumbnails and the rectified pair). Returns
    ``(result, corners)`` with corners a dict camera name -> Detection (or None) per frame."""
    left = _truth("opencv5")
    right = camcal.Camera("opencv5", K=[[615.0, 0, 318.0], [0, 616.0, 238.0], [0, 0, 1]],
                          dist=[-0.26, 0.08, 0.0, 0.0, 0.0], image_size=(640, 480))
    cam_from_rig = {"left": Pose.identity(),
                    "right": Pose.from_rvec([0.0, 0.03, 0.01], [-0.12, 0.0, 0.002])}
    rig = camcal.Rig({"left": left, "right": right}, cam_from_rig)
    target = parse(SPEC)
    poses = random_poses(left, target, n_frames, seed=seed, fill=(0.3, 0.45))
    rng = np.random.default_rng(seed)
    corners = {}
    for name in ("left", "right"):
        cam = rig.camera(name)
        dets = []
        for f, p in enumerate(poses):
            cfb = cam_from_rig[name] @ p
            uv = cam.project(target.object_points, cfb)
            inside = np.all(np.isfinite(uv), axis=1) & np.all(
                (uv > 0) & (uv < np.array(cam.image_size) - 1), axis=1)
            if (name == "right" and f < 2) or inside.sum() < 20:
                dets.append(None)
                continue
            obs = uv[inside] + rng.normal(0, 0.2, (int(inside.sum()), 2))
            src: str | int = f
            if images and folder is not None:
                img = render(cam, target, cfb, blur_px=0.6, noise=2.0, seed=f).image
                src = str(folder / f"{name}{f:02d}.png")
                cv2.imwrite(src, img)
            dets.append(Detection(src, cam.image_size, ids=target.ids[inside], pixels=obs,
                                  object_points=target.object_points[inside], ok=True,
                                  target=SPEC))
        corners[name] = dets
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = camcal.calibrate_rig(corners, fix=("skew", "k3"))
    return result, corners


@pytest.fixture(scope="module")
def scene():
    return make_scene()


# --- metrics against independent computations -----------------------------------------------
def test_regional_matches_a_loop_over_cells():
    rng = np.random.default_rng(0)
    size = (640, 480)
    uv = rng.uniform([-0.5, -0.5], [639.5, 479.5], (3000, 2))
    r = rng.normal(0, 0.3, (3000, 2)) + np.where(uv[:, :1] < 100, 0.5, 0.0)
    reg = metrics.regional(uv, r, size)
    assert reg.count.shape == (14, 20) and reg.count.sum() == 3000
    cw, ch = 640 / 20, 480 / 14
    for row, col in [(0, 0), (5, 1), (13, 19), (7, 10)]:
        m = ((uv[:, 0] + 0.5) // cw == col) & ((uv[:, 1] + 0.5) // ch == row)
        assert reg.count[row, col] == m.sum()
        np.testing.assert_allclose(reg.mean[row, col], r[m].mean(axis=0), atol=1e-12)
        dev = r[m] - r[m].mean(axis=0)
        spread = np.sqrt(np.sum(dev**2) / (2 * (m.sum() - 1)))
        np.testing.assert_allclose(reg.spread[row, col], spread, rtol=1e-9)
    # the biased left columns stand out in standard errors, the rest do not
    assert np.nanmin(reg.bias_z[:, :2]) > 3 and np.nanmedian(reg.bias_z[:, 5:]) < 2


def test_coverage_counts_and_empty_cells():
    uv = np.array([[0.0, 0.0], [639.0, 479.0], [320.0, 240.0], [320.0, 240.0], [np.nan, 1.0],
                   [-5.0, 10.0]])
    cov = metrics.coverage(uv, (640, 480))
    assert cov.count.sum() == 4  # NaN and outside rows ignored
    assert cov.count[0, 0] == 1 and cov.count[13, 19] == 1 and cov.count[7, 10] == 2
    assert cov.empty.sum() == 280 - 3
    assert cov.covered == pytest.approx(3 / 280)


def test_radial_component_sign_and_bins():
    c = np.array([320.0, 240.0])
    ang = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    rad = np.linspace(10, 200, 400)
    d = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    uv = c + rad[:, None] * d
    r = 0.01 * rad[:, None] * d  # projected farther out, growing with the radius
    out = metrics.radial(uv, r, c, n_bins=8)
    np.testing.assert_allclose(out.radius, rad, rtol=1e-12)
    np.testing.assert_allclose(out.radial, 0.01 * rad, rtol=1e-12)
    assert np.all(np.diff(out.mean_radial) > 0) and out.count.sum() == 400


def test_distortion_field_is_zero_for_a_pinhole_and_matches_opencv():
    pin = camcal.Camera("pinhole", K=[[500, 0, 320], [0, 500, 240], [0, 0, 1]],
                        image_size=(640, 480))
    df = metrics.distortion_field(pin, n=(16, 12))
    assert np.nanmax(df.magnitude) < 1e-9 and df.invertible.all()
    cam = _truth()
    df = metrics.distortion_field(cam, n=(16, 12))
    X, Y = np.meshgrid(df.x, df.y)
    uv = np.stack([X, Y], -1).reshape(-1, 1, 2)
    # independent reference: OpenCV's undistortPoints gives the ideal normalised point
    ideal = cv2.undistortPoints(uv, cam.K, cam.dist, criteria=(3, 200, 1e-14)).reshape(-1, 2)
    pin_px = ideal * [cam["fx"], cam["fy"]] + [cam["cx"], cam["cy"]]
    ref = np.linalg.norm(uv.reshape(-1, 2) - pin_px, axis=1).reshape(df.magnitude.shape)
    np.testing.assert_allclose(df.magnitude, ref, atol=1e-6)
    assert 40 < np.nanmax(df.magnitude) < 200  # a strong barrel lens moves the corners


def test_summary_counts_kept_and_all_corners(scene):
    res, dets, _ = scene
    cd = from_result(res, corners=dets).cameras[0]
    s = metrics.summary(cd)
    assert s["views"] == 12 and s["views_dropped"] == 1 and s["views_used"] == 11
    assert s["corners_rejected"] == 2
    assert s["rms_kept"] == pytest.approx(res.rms)
    r = np.concatenate([res.residuals[i] for i in range(12) if res.cam_from_board[i]])
    assert s["rms_all"] == pytest.approx(np.sqrt(np.mean(np.sum(r**2, axis=1))))
    assert s["rms_all"] > s["rms_kept"]


def test_working_distance_and_board_outlines(scene):
    res, dets, _ = scene
    cd = from_result(res, corners=dets).cameras[0]
    d = metrics.working_distance(cd)
    centres = [p.apply(dets[i].object_points).mean(axis=0)
               for i, p in enumerate(res.cam_from_board) if p is not None]
    assert d == pytest.approx(np.median(np.linalg.norm(centres, axis=1)), rel=1e-9)
    out = metrics.board_outlines(cd)
    assert out[-1] is None and out[0].shape == (4, 3)
    np.testing.assert_allclose(out[0].mean(axis=0), centres[0], atol=1e-9)


# --- the machine-readable details -----------------------------------------------------------
def test_json_details_hold_poses_residuals_covariance(scene):
    res, dets, _ = scene
    d = json.loads(json.dumps(json_details(res, dets), allow_nan=False))
    assert d["details_version"] == 1 and d["noise"]["sigma"] == pytest.approx(res.sigma)
    assert d["covariance"]["names"] == list(res.covariance_names)
    np.testing.assert_allclose(d["covariance"]["matrix"], res.covariance)
    assert d["fixed"] == ["skew"]
    for i, v in enumerate(d["view_details"]):
        p = res.cam_from_board[i]
        assert v["used"] == (p is not None)
        if p is None:
            assert v["residuals"] is None and v["dropped"]
            continue
        np.testing.assert_allclose(v["cam_from_board"]["rvec"], p.rvec, atol=1e-12)
        np.testing.assert_allclose(v["residuals"], res.residuals[i], atol=1e-6)
        np.testing.assert_allclose(v["pixels"], dets[i].pixels, atol=1e-6)
    rejected = {(o.view, o.index) for o in res.outliers if o.index is not None}
    got = {(i, rj["index"]) for i, v in enumerate(d["view_details"]) for rj in v["rejected"]}
    assert got == rejected and len(got) == 2


def test_load_result_from_json_with_details_gives_the_same_records(scene, tmp_path):
    res, dets, _ = scene
    doc = {"camera": camcal.io.native.to_mapping(camcal.io.CameraFile(
        res.camera, std=res.std, rms=res.rms)), "rms": res.rms, "views": [],
        "warnings": ["a warning"], "status": res.status, "details": json_details(res, dets)}
    p = tmp_path / "result.json"
    p.write_text(json.dumps(doc))
    data = load_result(p)
    a, b = data.cameras[0], from_result(res, corners=dets).cameras[0]
    assert a.has_residuals and data.warnings[0] == "a warning"
    # the outlier stage's findings are warnings too (calibrate only issues them)
    assert any(w.startswith("view 11 dropped: ") for w in data.warnings)
    assert "2 corner(s) rejected as outliers in 2 view(s) (1, 2)" in data.warnings
    np.testing.assert_allclose(a.r, b.r, atol=1e-6)
    np.testing.assert_array_equal(a.kept, b.kept)
    np.testing.assert_array_equal(a.ids, b.ids)
    assert a.drop_reasons.keys() == b.drop_reasons.keys()
    assert a.std == pytest.approx(b.std) and a.sigma == pytest.approx(b.sigma)


def test_camera_file_with_corners_reprojects_through_the_poses_it_records(scene, tmp_path):
    """A camera file camcal writes from a result records every view's pose and the outliers:
    the report re-projects the corners through them, the calibration's own residuals with
    nothing solved again."""
    res, dets, _ = scene
    camcal.save_camera(res, tmp_path / "camera.yaml", target=SPEC)
    save_corners(dets, tmp_path / "corners.json")
    data = load_result(tmp_path / "camera.yaml")  # corners.json beside it is found
    cd = data.cameras[0]
    assert cd.has_residuals and not any("recomputed" in n for n in data.notes)
    ref = from_result(res, corners=dets).cameras[0]
    np.testing.assert_allclose(cd.r, ref.r, rtol=0, atol=1e-9, equal_nan=True)
    np.testing.assert_array_equal(cd.kept, ref.kept)
    np.testing.assert_allclose(cd.per_view_rms, ref.per_view_rms, rtol=1e-12, equal_nan=True)
    assert cd.drop_reasons == ref.drop_reasons and cd.rejected == ref.rejected
    assert cd.std == pytest.approx(res.std, rel=1e-12)
    assert cd.std_views == pytest.approx(res.std_views, rel=1e-12)
    assert cd.sigma == pytest.approx(res.sigma, rel=1e-12)


@pytest.mark.parametrize("name", ["camera.yaml", "camera_opencv.yml"])
def test_camera_file_without_poses_estimates_them_with_the_intrinsics_held(scene, tmp_path,
                                                                          name):
    """A camera file without poses (an older camcal, a bare camera, a foreign format): each
    view's pose is estimated with the intrinsics held at the file's values, and the page says
    so."""
    res, dets, _ = scene
    camcal.save_camera(res.camera, tmp_path / name, std=res.std)
    save_corners(dets, tmp_path / "corners.json")
    data = load_result(tmp_path / name, corners=tmp_path / "corners.json")
    cd = data.cameras[0]
    assert cd.has_residuals and any("recomputed" in n for n in data.notes)
    ref = from_result(res, corners=dets).cameras[0]
    # the file's intrinsics are the optimum, so the re-estimated poses give the same residuals
    m = ref.kept & cd.kept
    assert m.sum() > 0.9 * ref.kept.sum()
    np.testing.assert_allclose(cd.r[m], ref.r[m], atol=1e-6)
    if name.endswith(".yaml"):  # the native file keeps the sigmas; OpenCV's holds none
        assert cd.std == pytest.approx(res.std, rel=1e-12)


# --- the page -------------------------------------------------------------------------------
def _page(tmp_path, res, **kw) -> str:
    p = write_report(res, tmp_path / "report.html", **kw)
    return p.read_text(encoding="utf-8")


def test_page_is_self_contained_and_shows_every_section(scene, tmp_path):
    res, dets, _ = scene
    text = _page(tmp_path, res, corners=dets, command="camcal calibrate x")
    assert "<script" not in text and "<link" not in text
    assert not re.search(r"""(src|href)\s*=\s*["'](?!data:|#)""", text)  # nothing external
    assert "http://" not in text.replace("http://www.w3.org", "")
    for anchor in ("summary", "parameters", "views", "residuals", "coverage", "lens",
                   "geometry", "appendix"):
        assert f'id="{anchor}"' in text
    for fid in ("views-camera", "field-camera", "hist-camera", "regional-camera",
                "radial-camera", "coverage-camera", "distortion-camera", "geometry-boards",
                "corr-camera"):
        assert f'id="{fid}"' in text, fid
    assert "figure could not be drawn" not in text
    assert "camcal calibrate x" in text and camcal.__version__ in text
    # the dropped view is listed with its reason; the rejected corners too
    dropped = next(o for o in res.outliers if o.index is None)
    assert dropped.reason.split("(")[0].strip() in text.replace("&gt;", ">")
    assert "Rejected corners (2)" in text
    # the parameter table holds the result's values exactly
    for n, v in zip(res.camera.param_names, res.camera.params, strict=True):
        m = re.search(rf'data-param="{n}" data-value="([^"]+)"', text)
        assert m and float(m.group(1)) == float(v)


def test_appendix_download_is_the_details_json(scene, tmp_path):
    import base64

    res, dets, _ = scene
    text = _page(tmp_path, res, corners=dets)
    m = re.search(r'download="camcal-report-data.json" href="data:application/json;base64,'
                  r'([^"]+)"', text)
    d = json.loads(base64.b64decode(m.group(1)))
    assert len(d["view_details"]) == 12
    np.testing.assert_allclose(d["view_details"][0]["residuals"], res.residuals[0], atol=1e-6)
    assert d["summary"]["camera"]["corners_rejected"] == 2


def test_thumbnails_from_images_draw_corners_and_worst_residuals(tmp_path):
    res, dets, _ = make_scene(n_views=8, folder=tmp_path, n_images=3, bad_view=False)
    text = _page(tmp_path, res, corners=dets)
    thumbs = re.findall(r'<figure class="thumb[^"]*"><svg viewBox="-0.5 -0.5 640 480"', text)
    assert len(thumbs) == 3
    assert text.count('<image href="data:image/jpeg;base64,') == 3
    assert "view01.png" in text and "<circle" in text


def test_no_pixels_means_no_residual_sections_and_says_why(scene, tmp_path):
    res, _, _ = scene
    res = res.replace(views=None)
    text = _page(tmp_path, res)  # no corners, and this result keeps no pixels
    assert 'id="residuals"' not in text and 'id="coverage"' not in text
    assert "No residual" in text and "corners" in text
    assert 'id="lens"' in text and 'id="parameters"' in text


def test_a_result_keeps_its_pixels_so_a_bare_report_has_residuals(scene, tmp_path):
    res, _, _ = scene
    assert res.views is not None
    text = _page(tmp_path, res)
    assert 'id="residuals"' in text and 'id="coverage"' in text


def test_uncertainty_extras_appear_when_the_result_has_them(scene, tmp_path):
    """View-robust sigma, projection-uncertainty maps and the valid region are drawn from the
    result; a result without them (as one read from a file that does not hold them) leaves
    them out, and the page says so."""
    res, dets, _ = scene
    text = _page(tmp_path, res, corners=dets)
    assert "+- sigma (view-robust)" in text and 'id="uncertainty-camera"' in text
    assert "valid region of the fitted distortion" in text
    assert "Projection-uncertainty maps: not shown" not in text
    assert "figure could not be drawn" not in text
    lean = res.replace(std_views={}, projection=None)
    assert res.std_views and res.projection is not None  # the original is unchanged
    text = _page(tmp_path, lean, corners=dets)
    assert "+- sigma (view-robust)" not in text and 'id="uncertainty-camera"' not in text
    assert "View-robust sigma: not in this result" in text
    assert "Projection-uncertainty maps: not shown" in text


def test_a_single_camera_is_the_rig_of_one_and_shows_no_rig_sections(scene, tmp_path):
    """One camera, from calibrate or from calibrate_rig with one camera: the same page, with
    no rig, baseline or rig-geometry sections (those are for several cameras)."""
    res, dets, _ = scene
    for result, name in ((res, "camera"), (None, "left")):
        if result is None:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                result = camcal.calibrate_rig({"left": dets})
        text = _page(tmp_path, result, corners=dets if name == "camera" else {"left": dets})
        for anchor in ("rig", "rig-graph", "geometry-rig", "rig-rectified"):
            assert f'id="{anchor}"' not in text, anchor
        assert 'id="geometry-boards"' in text and f'id="field-{name}"' in text
        assert "Baselines" not in text and f"Residuals - {name}" not in text
        assert "opencv5 camera, 640 x 480 px, 11 views" in text
    np.testing.assert_allclose(result.cameras["left"].params, res.camera.params, rtol=1e-9)


def test_fisheye_page(tmp_path):
    res, dets, _ = make_scene("fisheye", n_views=10, bad_view=False, bad_corners=0)
    text = _page(tmp_path, res, corners=dets)
    assert "fisheye camera" in text and "figure could not be drawn" not in text
    assert 'id="distortion-camera"' in text


def test_rig_page_has_cameras_baselines_and_observation_graph(tmp_path):
    result, corners = make_rig()
    text = _page(tmp_path, result, corners=corners)
    assert 'id="rig"' in text and 'id="rig-graph"' in text and 'id="geometry-rig"' in text
    assert "figure could not be drawn" not in text
    baseline = result.rig.baseline("left", "right")
    assert f"{baseline:.6g}" in text
    for n in ("left", "right"):
        assert f'id="field-{n}"' in text and f'data-camera="{n}"' in text
    data = from_result(result, corners=corners)
    obs = data.observations
    assert obs.shape == (2, 10) and np.all(obs[1, :2] == 0) and np.all(obs[0] > 0)
    right = data.cameras[1]
    assert right.drop_reasons[0] == "not seen by this camera"
    # per-camera residuals and uncertainty come from the rig result
    for k, n in enumerate(("left", "right")):
        cd = data.cameras[k]
        r = np.concatenate([x for x in result.residuals[n] if x is not None])
        np.testing.assert_allclose(cd.r[np.all(np.isfinite(cd.r), axis=1)],
                                   r[np.all(np.isfinite(r), axis=1)])
        assert cd.std["fx"] == pytest.approx(result.std[n]["fx"])
        assert cd.covariance.shape == (len(cd.covariance_names),) * 2
        assert "fx" in cd.covariance_names
        # each camera's projection-uncertainty maps, from the rig's own frame covariances
        assert f'id="uncertainty-{n}"' in text
        px = np.array([[320.0, 240.0], [10.0, 10.0]])
        np.testing.assert_allclose(cd.projection_uncertainty(px, distance=None),
                                   result.projection_uncertainty(px, None, camera=n))
    assert "Projection-uncertainty maps: not shown" not in text
    assert set(right.extrinsic_std) == {"rx", "ry", "rz", "tx", "ty", "tz"}


def test_unwritable_path_is_an_input_error_and_leaves_nothing(scene, tmp_path, monkeypatch):
    res, dets, _ = scene
    with pytest.raises(camcal.errors.InputError, match="does not exist"):
        write_report(res, tmp_path / "missing" / "r.html", corners=dets)
    with pytest.raises(camcal.errors.InputError, match="folder"):
        write_report(res, tmp_path, corners=dets)
    # a failure while the page is built leaves no file at all, not half of one
    import camcal.report.html as h

    def broken(*a, **k):
        raise RuntimeError("boom")

    monkeypatch.setattr(h, "render", broken)
    with pytest.raises(RuntimeError):
        write_report(res, tmp_path / "r.html", corners=dets)
    assert list(tmp_path.iterdir()) == []


# --- command line ---------------------------------------------------------------------------
def test_cli_report_from_camera_and_corners(scene, tmp_path, capsys):
    res, dets, _ = scene
    camcal.save_camera(res, tmp_path / "cam.yaml", target=SPEC)
    save_corners(dets, tmp_path / "c.json")
    out = tmp_path / "report.html"
    assert main(["report", str(tmp_path / "cam.yaml"), "--corners", str(tmp_path / "c.json"),
                 "-o", str(out)]) == 0
    text = out.read_text()
    assert 'id="residuals"' in text and "wrote" in capsys.readouterr().out


def test_cli_report_without_corners_says_why(scene, tmp_path, capsys):
    res, _, _ = scene
    camcal.save_camera(res, tmp_path / "cam.yaml")
    out = tmp_path / "report.html"
    assert main(["report", str(tmp_path / "cam.yaml"), "-o", str(out)]) == 0
    text = out.read_text()
    assert 'id="residuals"' not in text and "no corners file was found" in text
    assert "no residual" in capsys.readouterr().out


def test_cli_report_unwritable_path_exits_2_without_a_file(scene, tmp_path, capsys):
    res, _, _ = scene
    camcal.save_camera(res, tmp_path / "cam.yaml")
    target = tmp_path / "nope" / "report.html"
    assert main(["report", str(tmp_path / "cam.yaml"), "-o", str(target)]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert not target.parent.exists()
    assert main(["report", str(tmp_path / "missing.yaml"), "-o", str(tmp_path / "r.html")]) == 2
    assert not (tmp_path / "r.html").exists()


def test_cli_report_from_calibrate_json(tmp_path, capsys):
    """The JSON that `camcal calibrate --json` prints today, with its corners file."""
    _, dets, _ = make_scene(n_views=8, bad_view=False)
    save_corners(dets, tmp_path / "corners.json")
    assert main(["calibrate", "--corners", str(tmp_path / "corners.json"), "--json"]) == 0
    (tmp_path / "result.json").write_text(capsys.readouterr().out)
    out = tmp_path / "r.html"
    assert main(["report", str(tmp_path / "result.json"), "--corners",
                 str(tmp_path / "corners.json"), "-o", str(out)]) == 0
    text = out.read_text()
    assert 'id="residuals"' in text and 'id="field-camera"' in text


def test_result_report_method_writes_the_page(scene, tmp_path):
    """``res.report(path, corners=...)`` is ``write_report``; the result's own valid region
    (``camcal.validity``) is drawn and described."""
    res, dets, _ = scene
    out = res.report(tmp_path / "r.html", corners=dets)
    text = Path(out).read_text()
    assert 'id="field-camera"' in text and "valid region of the fitted distortion" in text
    assert "figure could not be drawn" not in text


def test_svg_bars_and_histogram_follow_the_numbers(scene):
    """The inline-SVG figures: each bar's height is its view's RMS on the axis scale, every
    dropped view has a cross, and the histogram's areas are the densities numpy computes."""
    from camcal.report import svg

    res, dets, _ = scene
    cd = from_result(res, corners=dets).cameras[0]
    text, w, h = svg.per_view_rms(cd)
    bars = re.findall(r'<rect x="[-\d.]+" y="([-\d.]+)" width="[\d.]+" height="([\d.]+)" '
                      r'fill="[^"]+"><title>view (\d+)[^<]*: ([\d.]+) px</title>', text)
    used = np.isfinite(cd.per_view_rms)
    assert len(bars) == int(used.sum()) and text.count("dropped:") == len(cd.drop_reasons)
    heights = {int(v): float(hh) for _, hh, v, _ in bars}
    k = max(heights, key=heights.get)
    for v, hh in heights.items():
        assert hh / heights[k] == pytest.approx(cd.per_view_rms[v] / cd.per_view_rms[k],
                                                rel=2e-3, abs=2e-3)
    text, _, _ = svg.residual_histogram(cd)
    assert text.count('fill="#d62728" fill-opacity="0.8"') == 1 and "rejected (2 corners)" in text
    # the linear panel: the filled area over the axis is the fraction of residuals in range
    path = re.search(r'<path d="([^"]+)" fill="#1f5fa8"', text).group(1)
    boxes = re.findall(r"M([\d.]+) ([\d.]+)V([\d.]+)H([\d.]+)V", path)
    area = sum((float(x1) - float(x0)) * (float(b) - float(t)) for x0, b, t, x1 in boxes)
    r = cd.r[cd.kept].reshape(-1)
    sigma = cd.sigma
    lim = max(4.5 * sigma, float(np.percentile(np.abs(r), 99.9)))
    peak = metrics.gaussian_pdf(np.array([0.0]), sigma)[0]
    dens, _ = np.histogram(r, np.linspace(-lim, lim, 61), density=False)
    top = 1.08 * max(dens.max() / (r.size * (2 * lim / 60)), peak)
    pw, ph = (814 - 62 - 14 - 70) / 2, 320 - 34 - 46
    expected = dens.sum() / r.size / (2 * lim * top) * pw * ph
    assert area == pytest.approx(expected, rel=2e-3)
