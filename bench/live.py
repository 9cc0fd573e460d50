"""camcal live: the frame rate delivered to a page, the delay from a frame's capture to its
display, and what a slow page and a page that never reads cost the others.

Run as ``python bench/live.py`` (``--seconds``, ``--cache``; ``--rig`` replays the video as
both cameras of a rig). A synthetic video of a hand-held
board (``camcal.synth.board_video``, 640x480 at 30 frames/s, MPEG-4 part 2, rendered once
into ``--cache``) is replayed by ``camcal live --source`` in its own process at the video's
own rate, as a camera would give it, while

* a page in headless Chromium (Debian's ``/usr/bin/chromium``, driven by playwright) shows it,
* a *slow* client reads a frame, waits ``--slow`` seconds (0.5), and acknowledges it,
* a *stalled* client opens the WebSocket and never reads a byte,

and the server's own figures are read from ``/state.json`` once a second: per client the
frames acknowledged per second and the delay from the frame's capture (the server reading it
from the source) to its acknowledgement, which the page sends once it has drawn the frame
(decoding and drawing included), and the part of it before the frame was ready to send (the
preview's corner search and the JPEG encoding). The server's resident memory is read from
``/proc`` at each poll: frames a page cannot take are dropped, so it must not grow with the
stalled client.

Each row is the median over the polls of the run's live part (the replay's first two seconds
left out). The machine is shared (two cores, several other jobs): its load is printed.

Measured (20 s replays, 640x480 at 30 frames/s; one page): at a load of 2.7-3.7, three runs
delivered 29.7 frames/s to the page (every frame the preview prepared) with a median delay
from capture to display of 13-17 ms (90th percentile 24-38 ms; 5-7 ms of it before the frame
was ready to send); at a load of 5-7, 13.5-29 frames/s and 27-123 ms (p90 58-198 ms). The
slow client got 2.0 frames/s (each the latest, its delay its own half second), the stalled
one a single frame, and the server's resident memory stayed within 108-125 MB throughout;
triage judged every frame. A rig of two cameras (``--rig``, load 2.8): 22.3 frames/s per
camera, 62 ms median delay (p90 124 ms), 2 of 573 frames not judged, 248 MB at most.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
from pathlib import Path

import numpy as np

import camcal

CHROMIUM = Path(os.environ.get("CAMCAL_CHROMIUM", "/usr/bin/chromium"))
TARGET = "chessboard:9x6:0.03"


def video(cache: Path, w: int, h: int, n: int) -> Path:
    from camcal.synth import board_video

    cache.mkdir(parents=True, exist_ok=True)
    path = cache / f"live_{w}x{h}_{n}.mp4"
    if not path.exists():
        f = 0.9 * w
        cam = camcal.Camera("opencv5", K=np.array([[f, 0, (w - 1) / 2], [0, f, (h - 1) / 2],
                                                   [0, 0, 1.0]]),
                            dist=np.array([-0.1, 0.02, 0, 0, 0]), image_size=(w, h))
        t0 = time.perf_counter()
        board_video(path, cam, TARGET, n_frames=n, seed=3, fourcc="mp4v")
        print(f"rendered {path} ({n} frames) in {time.perf_counter() - t0:.0f} s", flush=True)
    return path


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def get_state(url: str) -> dict:
    with urllib.request.urlopen(url + "state.json", timeout=5) as r:
        return json.load(r)


def rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def slow_client(url: str, pause: float, stop: threading.Event, out: dict) -> None:
    """Read a frame, wait ``pause``, acknowledge it; count what arrived."""
    import aiohttp

    async def run():
        async with aiohttp.ClientSession() as s, s.ws_connect(url.replace("http", "ws") + "ws",
                                                               max_msg_size=0) as ws:
            while not stop.is_set():
                try:
                    msg = await ws.receive(timeout=1.0)
                except TimeoutError:
                    continue
                if msg.type == aiohttp.WSMsgType.BINARY:
                    n = int.from_bytes(msg.data[:4], "big")
                    head = json.loads(msg.data[4:4 + n])
                    out["frames"] = out.get("frames", 0) + 1
                    await asyncio.sleep(pause)
                    await ws.send_str(json.dumps({"ack": head["seq"]}))
                elif msg.type in (aiohttp.WSMsgType.CLOSED, aiohttp.WSMsgType.ERROR):
                    return

    asyncio.run(run())


def stalled_client(url: str) -> socket.socket:
    """Open the WebSocket (the handshake only) and never read from it again."""
    host, port = url.split("//")[1].strip("/").split(":")
    s = socket.create_connection((host, int(port)))
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    s.sendall(b"GET /ws HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
              b"Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n")
    return s


def run(args) -> None:
    from playwright.sync_api import sync_playwright

    path = video(args.cache, 640, 480, int(args.seconds * 30))
    port = free_port()
    out_dir = Path(tempfile.mkdtemp(prefix="camcal-live-bench-"))
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    sources = ["--source", str(path)] if not args.rig else [
        "--source", f"left={path}", "--source", f"right={path}"]
    proc = subprocess.Popen([sys.executable, "-m", "camcal.cli", "live", *sources,
                             "--target", TARGET, "-o", str(out_dir / "camera.yaml"),
                             "--port", str(port)], env=env, stdout=subprocess.PIPE, text=True)
    url = f"http://127.0.0.1:{port}/"
    try:
        proc.stdout.readline()  # "camcal live: ... on URL"
        print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; replaying "
              f"{path.name} ({args.seconds:g} s at 30 frames/s, 640x480)"
              f"{' as both cameras of a rig (frames/s: per camera)' if args.rig else ''}\n",
              flush=True)
        stop = threading.Event()
        slow: dict = {}
        th = threading.Thread(target=slow_client, args=(url, args.slow, stop, slow), daemon=True)
        polls = []
        with sync_playwright() as p:
            b = p.chromium.launch(executable_path=str(CHROMIUM),
                                  args=["--headless", "--no-sandbox", "--disable-gpu"])
            page = b.new_page(viewport={"width": 1280, "height": 800})
            page.goto(url)
            th.start()
            stalled = stalled_client(url)
            t0 = time.monotonic()
            while time.monotonic() - t0 < args.seconds + 1:
                time.sleep(1.0)
                st = get_state(url)
                if st["ended"]:
                    break
                st["rss"] = rss_mb(proc.pid)
                st["t"] = time.monotonic() - t0
                polls.append(st)
            b.close()
        stop.set()
        stalled.close()
        th.join(5)
        report(polls, slow, 2 if args.rig else 1)
    finally:
        proc.send_signal(2)
        proc.wait(20)


def med(v: list) -> str:
    return f"{statistics.median(v):.1f}" if v else "-"


def report(polls: list, slow: dict, n_cameras: int = 1) -> None:
    live = [p for p in polls if p["t"] > 2.0] or polls
    by_id: dict = {}
    for p in live:
        for c in p["clients"]:
            by_id.setdefault(c["id"], []).append(c)
    names = {}
    for cid, rows in by_id.items():
        fr = rows[-1]["frames"]
        names[cid] = "page (Chromium)" if fr > 50 else ("stalled (never reads)" if fr <= 2
                                                         else "slow (0.5 s per frame)")
    print("| client | frames sent | frames/s delivered | delay median ms | delay p90 ms | "
          "of which capture to ready, median ms |")
    print("|---|---|---|---|---|---|")
    for cid, rows in sorted(by_id.items()):
        fps = [r["fps"] / n_cameras for r in rows if r["fps"] is not None]
        dm = [r["delay_ms"] for r in rows if r["delay_ms"] is not None]
        d9 = [r["delay_ms_p90"] for r in rows if r["delay_ms_p90"] is not None]
        pm = [r["prepare_ms"] for r in rows if r.get("prepare_ms") is not None]
        print(f"| {names[cid]} | {rows[-1]['frames']} | {med(fps)} | {med(dm)} | {med(d9)} | "
              f"{med(pm)} |")
    first, last = live[0], live[-1]
    span = last["t"] - first["t"]
    print(f"\nsource frames read: {(last['frames'] - first['frames']) / max(span, 1e-9):.1f}/s; "
          f"pictures prepared: "
          f"{(last['shown'] - first['shown']) / max(span, 1e-9) / n_cameras:.1f}/s; "
          f"triage judged {last['judged']} of {last['frames']} frames "
          f"({last['triage_skipped']} skipped while busy); {last['candidates']} views kept, "
          f"{last['views']} chosen")
    rss = [p["rss"] for p in live]
    print(f"server resident memory: {rss[0]:.0f} MB at {first['t']:.0f} s, max {max(rss):.0f} "
          f"MB, {rss[-1]:.0f} MB at {last['t']:.0f} s; the slow client received "
          f"{slow.get('frames', 0)} frames")
    prog = last.get("progress") or {}
    print(f"last analysis (selection + calibration + guidance) took {prog.get('seconds')} s")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="length of the replay")
    ap.add_argument("--slow", type=float, default=0.5, help="the slow client's pause per frame")
    ap.add_argument("--rig", action="store_true", help="the video as both cameras of a rig")
    ap.add_argument("--cache", type=Path,
                    default=Path(tempfile.gettempdir()) / "camcal_bench_live",
                    help="where the synthetic video is kept between runs")
    args = ap.parse_args(argv)
    if not CHROMIUM.exists():
        sys.exit(f"no Chromium at {CHROMIUM} (apt-get install -y chromium)")
    run(args)


if __name__ == "__main__":
    main()
