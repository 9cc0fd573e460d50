"""Live calibration in the browser: the camera's picture, the coverage and where to hold the
board next, on a local web page (``camcal live``).

A :class:`Session` (:mod:`camcal.live.session`) reads a camera or a replayed video
(:mod:`camcal.live.sources`) - or a rig's, one frame of each a moment - judges every frame it
can with the offline pipeline's triage,
keeps the views that pipeline keeps, reruns the view selection, a calibration and the
guidance as views arrive (:mod:`camcal.live.analysis`), and calibrates when asked. The
server (:mod:`camcal.live.server`, aiohttp) serves the page from the package
(``camcal/live/static``: no network needed) and streams the frames over a WebSocket,
dropping frames a slow page cannot take. The page draws the corners found
(:mod:`camcal.live.preview`), the next suggested pose's outline, and the coverage of the
kept views.

The server needs the ``live`` extra (``pip install 'camcal[live]'``: aiohttp); the session
itself does not.
"""

from camcal.live.sources import Captured, LiveSource, open_camera, open_replay

__all__ = ["Captured", "LiveSource", "Session", "open_camera", "open_replay", "serve"]


def __getattr__(name: str):
    if name == "Session":
        from camcal.live.session import Session

        return Session
    if name == "serve":
        from camcal.live.server import serve

        return serve
    raise AttributeError(f"module 'camcal.live' has no attribute {name!r}")
