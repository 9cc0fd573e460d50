"""Stage 5b of calibration: the one result of a fitted calibration (any number of cameras) and
the messages it carries.

Every camera gets the same figures and checks; a single camera is the rig of one (its messages
carry no camera prefix).
"""

from __future__ import annotations

import numpy as np

from camcal.calibration.projection import projection_model
from camcal.calibration.result import CameraResult, RigResult
from camcal.calibration.start import CameraStart
from camcal.calibration.summary import (
    Summary,
    extrinsics_cov,
    std_of,
    validity_check,
    warp_cov,
)
from camcal.calibration.views import CameraViews, Outlier
from camcal.camera import Camera
from camcal.geometry.pose import Pose
from camcal.rig import Rig

__all__ = ["rig_result", "Messages"]


class Messages:
    """The warnings of a calibration as they are gathered: general ones, then model-error
    evidence (issued as :class:`camcal.errors.ModelErrorWarning`)."""

    def __init__(self):
        self.general: list[str] = []
        self.model_error: list[str] = []

    @property
    def all(self) -> list[str]:
        return self.general + self.model_error


def _not_converged(summ: Summary) -> list[str]:
    res = summ.sol.result
    if res.status in ("gradient", "cost", "step"):
        return []
    return [f"the optimiser did not converge ({res.message}); the result may not be a minimum "
            "- check the views or raise max_iterations"]


def _dropped(start: CameraStart, cv: CameraViews) -> list[Outlier]:
    """The views the closed form could not start, by frame number."""
    return [Outlier(cv.seen[o.view], o.index, o.reason) for o in start.init.dropped]


def _camera_result(summ: Summary, c: int, cv: CameraViews, start: CameraStart, label: str,
                   msgs: Messages, vinv, advice=None) -> CameraResult:
    cb = summ.sol.cameras[c]
    camera = Camera(cb.lens, params=cb.params, image_size=cv.image_size)
    names, cov = summ.camera_block_cov(c, "classical")
    _, cov_v = summ.camera_block_cov(c, "views")
    who = f"camera {label}: " if label else ""
    dropped = _dropped(start, cv)
    msgs.general += summ.messages(c, label)
    valid_msg, region = validity_check(camera)
    if valid_msg:
        msgs.general.append(who + valid_msg)
    model_msgs = summ.model_error(c, label, None if advice is None else lambda: advice(c))
    msgs.model_error += model_msgs
    ext = extrinsics_cov(summ, c, "classical")
    ext_v = extrinsics_cov(summ, c, "views")
    deg = ("rx", "ry", "rz")
    return CameraResult(
        name=cv.name, camera=camera, rms=summ.per_camera_rms[c],
        per_view_rms=summ.per_frame_rms[:, c].copy(), residuals=summ.residuals[c],
        outliers=dropped + summ.outliers[c], covariance=cov, covariance_names=tuple(names),
        std=std_of(names, cov), covariance_views=cov_v, std_views=std_of(names, cov_v),
        fixed=tuple(start.fixed), model_error=model_msgs, rms_all=summ.camera_rms_all[c],
        rejected_regions=summ.rejected_regions[c], validity=region,
        initial_params=start.init.params, projection=projection_model(summ, c, vinv),
        views=cv.by_frame,
        extrinsics_std={} if ext is None else std_of(*ext, degrees=deg),
        extrinsics_std_views={} if ext_v is None else std_of(*ext_v, degrees=deg),
    )


def _joint_covariance(summ: Summary, names):
    """``(names, classical, views)`` over every free intrinsic (``"left.fx"``) and every
    camera's extrinsics (``"right.rx"``), as full-parameter coordinates."""
    prob = summ.sol.problem
    S = prob.n_shared
    cov_names, rows = [], []
    for c, n in enumerate(names):
        cb = prob.cameras[c]
        o0, o1 = prob.intr_offsets[c], prob.intr_offsets[c + 1]
        B = prob.subs[c].basis
        for p in (p for p in cb.lens.param_names if p in cb.free):
            row = np.zeros(S)
            row[o0:o1] = B[cb.lens.param_names.index(p)]
            rows.append(row)
            cov_names.append(f"{n}.{p}")
    for c, n in enumerate(names):
        e = prob.ext_offsets[c]
        if e is None:
            continue
        for k, p in enumerate(("rx", "ry", "rz", "tx", "ty", "tz")):
            row = np.zeros(S)
            row[e + k] = 1.0
            rows.append(row)
            cov_names.append(f"{n}.{p}")
    T = np.array(rows) if rows else np.zeros((0, S))
    return tuple(cov_names), T @ summ.unc.classical @ T.T, T @ summ.unc.views @ T.T


def rig_result(summ: Summary, cams: list[CameraViews], starts: list[CameraStart],
               advice=None) -> tuple[RigResult, Messages]:
    """The result of a fitted calibration and its messages (not issued yet: the driver issues
    them once, when every stage has added its own). ``advice(c)``: the text that ends camera
    ``c``'s model-error warnings (:mod:`camcal.calibration.advice`), asked only where there is
    model-error evidence."""
    sol, res = summ.sol, summ.sol.result
    names = [cv.name for cv in cams]
    single = len(names) == 1
    msgs = Messages()
    for c, cv in enumerate(cams):  # what the starts found, before what the fit says
        who = "" if single else f"camera {cv.name}: "
        msgs.general += [f"{who}view {o.view} dropped: {o.reason}"
                         for o in _dropped(starts[c], cv)]
        msgs.general += [who + n for n in starts[c].init.notes]
    msgs.general += _not_converged(summ)
    msgs.general += summ.unc.fallbacks
    # the same for every camera's projection (inverted once, by the covariance's reduction)
    vinv = summ.unc.pose_inverse
    if vinv is None:
        vinv = np.linalg.inv(res.normal_equations.V)
    results = {}
    for c, cv in enumerate(cams):
        results[cv.name] = _camera_result(summ, c, cv, starts[c], "" if single else cv.name,
                                          msgs, vinv, advice)
    poses = {n: (Pose.identity() if c == 0 else Pose._trusted(sol.cam_R[c], sol.cam_t[c]))
             for c, n in enumerate(names)}
    rig = Rig({n: results[n].camera for n in names}, poses)
    cov_names, cov, cov_v = _joint_covariance(summ, names)
    wc, wv = warp_cov(summ, "classical"), warp_cov(summ, "views")
    out = RigResult(
        rig=rig, rig_from_board=summ.poses, rms=summ.rms, per_frame_rms=summ.per_frame_rms,
        covariance=cov, covariance_names=cov_names, covariance_views=cov_v,
        sigma=summ.unc.sigma, dof=summ.unc.dof, status=res.status, message=res.message,
        iterations=sum(s.iterations for s in sol.stages), cost=res.cost,
        camera_results=results, stages=sol.stages, fallbacks=list(summ.unc.fallbacks),
        board_warp=None if sol.warp is None else tuple(float(v) for v in sol.warp.values),
        board_warp_std={} if wc is None else std_of(*wc),
        board_warp_std_views={} if wv is None else std_of(*wv),
        regularization_share=_regularization_share(summ))
    return out, msgs


def _regularization_share(summ: Summary) -> float | None:
    prob, res = summ.sol.problem, summ.sol.result
    if prob.prior(res.z) is None:
        return None
    return float(prob.prior_cost(res.z) / res.cost) if res.cost > 0 else 0.0
