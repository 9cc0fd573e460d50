"""The report's capture sections: which frames the view selection kept, and where to hold the
board next (computed by the caller: the report itself never calibrates)."""

from __future__ import annotations

import warnings

import camcal
from camcal.synth import board_points, observe, random_poses

SIZE = (1280, 960)
CAM = camcal.Camera("opencv5", K=[[1000, 0, 640], [0, 999, 480], [0, 0, 1]],
                    dist=[-0.2, 0.08, 8e-4, -4e-4, 0], image_size=SIZE)


def test_kept_frames_and_the_next_views_are_on_the_page(tmp_path):
    obj = board_points()
    poses = random_poses(CAM, obj, 24, seed=3)
    views = [(obj, u) for u in observe(CAM, obj, poses, 0.3, seed=4)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sel = camcal.select_views(views, SIZE)
        res = camcal.calibrate([views[i][0] for i in sel], [views[i][1] for i in sel], SIZE)
        g = camcal.guide(res, "chessboard:10x7:0.03", n=3)
    text = res.report(tmp_path / "r.html", selection=sel, guidance=g).read_text()
    assert 'id="kept"' in text and text.count("<tr>") > len(sel)
    for src in sel.sources:
        assert f"<code>{src}</code>" in text
    assert 'id="next"' in text and 'id="guidance"' in text
    for s in g.suggestions:
        assert s.description in text
    plain = res.report(tmp_path / "p.html").read_text()
    assert 'id="kept"' not in plain and 'id="next"' not in plain
