"""Lens-model conversion (issue 24, item 4): a model fitted to another's projection, its fit
error, and the refusals."""

from __future__ import annotations

import numpy as np
import pytest

import camcal
from camcal import io, models
from camcal.convert import DEFAULT_TOL, convert_model
from camcal.errors import InputError
from camcal.models.base import PerspectiveModel
from camcal.validity import valid_region


def wide_ds() -> camcal.Camera:
    """A double-sphere lens of 124 degrees across the image's diagonal (62 at its corners)."""
    return camcal.Camera("ds", params=[300.0, 300.0, 319.5, 239.5, 0.0, -0.2, 0.6],
                         image_size=(640, 480))


def fisheye_190() -> camcal.Camera:
    """A Kannala-Brandt fisheye whose image spans 190 degrees horizontally."""
    f = 320.0 / np.radians(95.0)
    return camcal.Camera("fisheye", params=[f, f, 319.5, 239.5, 0.0, 0.01, -0.002, 0.0, 0.0],
                         image_size=(640, 480))


def region_rays(cam: camcal.Camera, n: int = 2000, seed: int = 0):
    """Random pixels (not the fit's grid) inside the camera's valid region and their rays."""
    rng = np.random.default_rng(seed)
    w, h = cam.image_size
    uv = rng.uniform([0, 0], [w - 1, h - 1], (n, 2))
    uv = uv[valid_region(cam).contains(uv)]
    rays, ok = cam.unproject(uv, return_ok=True)
    return uv[ok], rays[ok]


def test_double_sphere_to_opencv8_over_a_120_degree_lens():
    src = wide_ds()
    conv = convert_model(src, "opencv8")
    assert conv.camera.model == "opencv8" and conv.camera.image_size == src.image_size
    assert conv.max_angle > 60.0
    assert conv.worst < 0.05 and conv.rms <= conv.worst
    # independent pixels: the converted camera sees every ray where the source does
    uv, rays = region_rays(src)
    assert uv.shape[0] > 1500
    err = np.hypot(*(conv.camera.project(rays) - uv).T)
    assert err.max() < 0.05
    # the map: the fitted errors where the region is, NaN elsewhere
    assert conv.error_map.shape == conv.grid.shape[:2]
    assert np.nanmax(conv.error_map) <= conv.worst
    assert np.count_nonzero(np.isfinite(conv.error_map)) == conv.n_fitted
    assert conv.errors.size > 1.9 * conv.n_fitted  # and the centres of the grid's cells
    assert conv.camera["skew"] == 0.0


def test_a_190_degree_fisheye_is_refused_as_a_perspective_model():
    with pytest.raises(InputError, match=r"reaches 1\d\d\.\d degrees off the axis.*perspective "
                       r"model.*below 90 degrees.*fisheye") as e:
        convert_model(fisheye_190(), "opencv5")
    assert "cannot convert the fisheye camera to opencv5" in str(e.value)
    # a wide-angle model holds it
    conv = convert_model(fisheye_190(), "ds", tol=None)
    assert conv.max_angle > 95.0 and np.isfinite(conv.worst)


def test_a_fit_above_the_tolerance_is_refused_with_its_figures():
    with pytest.raises(InputError, match=r"within 0.1 px: the best fit is off by [\d.]+ px at "
                       r"worst \(rms [\d.e-]+ px\).*tol="):
        convert_model(wide_ds(), "opencv5")
    conv = convert_model(wide_ds(), "opencv5", tol=None)
    assert conv.worst > 1.0  # five coefficients cannot follow this lens to its corners
    assert convert_model(wide_ds(), "opencv5", tol=conv.worst * 1.01).worst == conv.worst


def test_a_supersets_fit_is_exact_and_keeps_the_coefficients():
    src = camcal.Camera("opencv5", params=[812.0, 798.0, 321.2, 243.9, 0.0, -0.21, 0.043, 0.0012,
                                           -0.0007, 0.011], image_size=(640, 480))
    conv = convert_model(src, "opencv8")
    assert conv.worst < 1e-8
    np.testing.assert_allclose(conv.camera.params[:10], src.params, rtol=0, atol=1e-7)
    np.testing.assert_allclose(conv.camera.dist[5:], 0.0, atol=1e-7)


def test_skew_is_fitted_only_when_the_source_has_it():
    src = camcal.Camera("opencv4", params=[800.0, 790.0, 320.0, 240.0, 1.5, -0.1, 0.01, 0, 0],
                        image_size=(640, 480))
    conv = convert_model(src, "opencv5")
    assert conv.camera["skew"] == pytest.approx(1.5, abs=1e-6) and conv.worst < 1e-6


def test_bad_input():
    with pytest.raises(InputError, match="camcal.Camera"):
        convert_model("cam.yaml", "opencv8")
    with pytest.raises(InputError, match="image_size"):
        convert_model(camcal.Camera("pinhole", K=np.eye(3)), "opencv8")
    with pytest.raises(InputError, match="unknown lens model"):
        convert_model(wide_ds(), "opencv9")
    with pytest.raises(InputError, match="tol"):
        convert_model(wide_ds(), "opencv8", tol=-1)
    with pytest.raises(InputError, match="valid_region"):
        convert_model(wide_ds(), "opencv8", region=valid_region(fisheye_190()))


# --- every pair of models -------------------------------------------------------------------
def example(model: str) -> camcal.Camera:
    lens = models.get(model)
    return camcal.Camera(model, params=[*lens.example[:4], 0.0, *lens.example[5:]],
                         image_size=(640, 480))


#: Models with few enough parameters for every pair to be fitted in a unit test's time; a
#: spline's hundreds of knots (seconds per fit with its dense Jacobian) are tested apart.
LEAN = [m for m in models.names() if models.get(m).n_params <= 30]
RICH = [m for m in models.names() if m not in LEAN]
PAIRS = [(a, b) for a in LEAN for b in LEAN]
GRID = (24, 18)


def _superset(a: str, b: str) -> bool:
    la, lb = models.get(a), models.get(b)
    return la.family == lb.family != "" and la.dist_names == lb.dist_names[: la.n_dist]


@pytest.mark.parametrize("a, b", PAIRS)
def test_every_pair_round_trips_where_representable_and_refuses_where_not(a, b):
    src = example(a)
    reach = float(np.degrees(np.arccos(np.nanmin(src.unproject(
        valid_region(src, grid=GRID).pixels.reshape(-1, 2))[:, 2]))))
    try:
        conv = convert_model(src, b, grid=GRID)
    except InputError as exc:
        msg = str(exc)
        assert msg.startswith(f"cannot convert the {a} camera to {b}"), msg
        assert not _superset(a, b), msg  # a model always holds a camera of its prefix
        if reach >= 90.0 and isinstance(models.get(b), PerspectiveModel):
            assert "perspective model" in msg
        return
    assert not (reach >= 90.0 and isinstance(models.get(b), PerspectiveModel)), (a, b, reach)
    assert conv.worst <= DEFAULT_TOL
    if _superset(a, b):
        assert conv.worst < 1e-6, (a, b, conv.worst)
    back = convert_model(conv.camera, a, grid=GRID, tol=None)
    # where both the source and the converted camera are valid (the back conversion fits the
    # converted camera's region)
    uv, rays = region_rays(src, 400)
    inside = valid_region(conv.camera, grid=GRID).contains(uv)
    assert inside.mean() > 0.5, (a, b)
    uv, rays = uv[inside], rays[inside]
    again = back.camera.project(rays)
    ok = np.all(np.isfinite(again), axis=1)
    assert ok.mean() > 0.95, (a, b)
    assert np.hypot(*(again[ok] - uv[ok]).T).max() <= 2 * DEFAULT_TOL, (a, b)


@pytest.mark.skipif(not RICH, reason="no registered model has more than 30 parameters (mrcal's "
                    "splined model has hundreds): nothing to test apart")
@pytest.mark.parametrize("model", RICH or ["none"])
def test_a_rich_model_holds_a_smooth_lens_and_converts_back(model):
    src = wide_ds()
    conv = convert_model(src, model)
    assert conv.worst <= DEFAULT_TOL
    uv, rays = region_rays(src, 600)
    assert np.hypot(*(conv.camera.project(rays) - uv).T).max() <= DEFAULT_TOL
    back = convert_model(conv.camera, "ds")
    np.testing.assert_allclose(back.camera.params, src.params, rtol=0, atol=0.05)


def test_the_cli_converts_maps_and_refuses(tmp_path, capsys):
    from camcal import cli

    src = io.save_camera(wide_ds(), tmp_path / "ds.yaml")
    out, page, png = tmp_path / "o8.yaml", tmp_path / "fit.html", tmp_path / "fit.png"
    assert cli.main(["convert", str(src), "--model", "opencv8", "-o", str(out), "--report",
                     str(page)]) == 0
    text = capsys.readouterr().out
    assert "converted ds -> opencv8: fit error rms" in text and "worst" in text
    assert io.load_camera(out).model == "opencv8"
    html = page.read_text()
    assert "Lens model conversion" in html and "data:image/png;base64," in html
    assert cli.main(["convert", str(src), "--model", "opencv8", "-o",
                     str(tmp_path / "o8.cameramodel"), "--report", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    capsys.readouterr()
    bad = tmp_path / "o5.yaml"
    assert cli.main(["convert", str(src), "--model", "opencv5", "-o", str(bad), "--report",
                     str(tmp_path / "r.png")]) == 2
    err = capsys.readouterr().err
    assert "cannot convert the ds camera to opencv5 within 0.1 px" in err
    assert not bad.exists() and not (tmp_path / "r.png").exists()
    assert cli.main(["convert", str(src), "--model", "opencv5", "--tol", "0", "-o",
                     str(bad)]) == 0
    assert cli.main(["convert", str(src), "--report", str(page), "-o", str(bad)]) == 2
    # a rig: each camera converted, poses kept
    rig = camcal.Rig({"l": wide_ds(), "r": wide_ds()},
                     {"l": camcal.Pose.identity(), "r": camcal.Pose.from_rvec([0, 0.1, 0],
                                                                              [-0.1, 0, 0])})
    (rp,) = io.save_rig(rig, tmp_path / "rig.yaml")
    assert cli.main(["convert", str(rp), "--model", "opencv8", "-o",
                     str(tmp_path / "rig8.yaml")]) == 0
    back = io.load_rig(tmp_path / "rig8.yaml")
    assert [back.camera(n).model for n in back.names] == ["opencv8", "opencv8"]
    np.testing.assert_allclose(back.pose("l", "r").matrix, rig.pose("l", "r").matrix, atol=1e-15)
