"""Exported media plays, and seeks to a frame, in another tool's page (issue 30 item 9).

Label Studio's player is ``<video crossorigin="anonymous">`` on Label Studio's own origin. Here a
page on one origin plays an ``export --playable`` copy served by ``v2c-data serve-media`` on
another, seeks to a frame, and reads the frame back through a canvas (which the browser allows
only with CORS): the frame's own bar code says which frame it is. The same page against
``python -m http.server`` (what users try first) cannot load the video.
"""

from __future__ import annotations

import base64
import functools
import http.server
import os
import subprocess
import sys
import threading
from pathlib import Path

import cv2
import httpx
import numpy as np
import pytest

from review_helpers import CHROMIUM, CHROMIUM_ARGS, make_review_dataset
from v2c_data.annotations.export import export_dataset
from v2c_data.synthetic.indexed import decode_index

pytestmark = pytest.mark.slow

PAGE = """<!doctype html><title>loading</title>
<video id="v" crossorigin="anonymous" muted preload="auto" src="SRC"></video>
<script>
const v = document.getElementById("v");
v.addEventListener("error", () => { document.title = "error " + (v.error && v.error.code); });
v.addEventListener("loadedmetadata", () => { v.currentTime = TIME; });
v.addEventListener("seeked", () => {
  const c = document.createElement("canvas"); c.width = v.videoWidth; c.height = v.videoHeight;
  c.getContext("2d").drawImage(v, 0, 0);
  try { window.frame = c.toDataURL("image/png"); document.title = "seeked"; }
  catch (e) { document.title = "tainted " + e.name; }
});
</script>"""


def _static_server(root: Path) -> tuple[http.server.ThreadingHTTPServer, int]:
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(root))
    srv = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=srv.serve_forever, daemon=True).start()
    return srv, srv.server_address[1]


def _serve_media(folder: Path, *origins: str) -> tuple[subprocess.Popen, str]:
    args = [sys.executable, "-m", "v2c_data.cli.main", "serve-media", str(folder), "--port", "0"]
    for o in origins:
        args += ["--allow-origin", o]
    p = subprocess.Popen(
        args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env={**os.environ, "COLUMNS": "200"}
    )
    for line in p.stdout:
        if line.startswith("http://"):
            return p, line.strip()
    raise AssertionError(f"serve-media printed no URL: {p.stderr.read()}")


@pytest.fixture(scope="module")
def exported(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("media")
    ds = make_review_dataset(root, clips=(20, 30, 25), n_videos=1, tag=False)
    out = root / "ls"
    export_dataset(ds, "label-studio", out, playable=True, media_url="http://127.0.0.1:1")
    assert list((out / "media").glob("*.webm"))
    return out


def _play(page_root: Path, src: str, frame: int, fps: float):
    from playwright.sync_api import sync_playwright

    (page_root / "index.html").write_text(PAGE.replace("SRC", src).replace("TIME", repr((frame + 0.5) / fps)))
    srv, port = _static_server(page_root)
    try:
        with sync_playwright() as pw:
            b = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
            pg = b.new_page()
            pg.goto(f"http://127.0.0.1:{port}/index.html")
            pg.wait_for_function("document.title !== 'loading'", timeout=30_000)
            title, data = pg.title(), pg.evaluate("window.frame || null")
            b.close()
    finally:
        srv.shutdown()
    return port, title, data


def test_a_page_on_another_origin_plays_and_seeks_the_media(exported, tmp_path):
    import json

    meta = json.loads(next((exported / "media").glob("*.json")).read_text())
    webm = next((exported / "media").glob("*.webm")).name
    fps = float(meta["fps"])
    page_root = tmp_path / "page"
    page_root.mkdir()
    # the page's origin must be known before serve-media starts: take a free port for it first
    probe, page_port = _static_server(page_root)
    probe.shutdown()
    probe.server_close()
    proc, prefix = _serve_media(exported, f"http://127.0.0.1:{page_port}")
    try:
        # the bare HTTP facts: Range answered, CORS only for the origin named, Host checked
        url = f"{prefix}/media/{webm}"
        r = httpx.get(url, headers={"range": "bytes=0-99", "origin": f"http://127.0.0.1:{page_port}"})
        assert r.status_code == 206 and len(r.content) == 100 and r.headers["content-range"].startswith("bytes 0-99/")
        assert r.headers["access-control-allow-origin"] == f"http://127.0.0.1:{page_port}"
        assert "access-control-allow-origin" not in httpx.get(url, headers={"origin": "http://evil.example"}).headers
        assert httpx.get(url, headers={"host": "evil.example"}).status_code == 403
        assert httpx.get(f"{prefix}/../../etc/passwd").status_code == 404
        # the page: plays, seeks to frame 37, and the canvas readback shows frame 37
        frame = 37
        srv_port, title, data = _page_at(page_root, page_port, url, frame, fps)
        assert title == "seeked", title
        png = cv2.imdecode(np.frombuffer(base64.b64decode(data.split(",", 1)[1]), np.uint8), cv2.IMREAD_COLOR)
        assert decode_index(png) == meta["frames"][frame]  # the source frame the copy holds there
    finally:
        proc.terminate()
        proc.wait(10)
    # what users try first: python -m http.server sends no CORS header, the video does not load
    plain, plain_port = _static_server(exported)
    try:
        _, title, data = _play(page_root, f"http://127.0.0.1:{plain_port}/media/{webm}", frame, fps)
        assert title.startswith(("error", "tainted")) and data is None, title
    finally:
        plain.shutdown()


def _page_at(page_root: Path, port: int, src: str, frame: int, fps: float):
    """_play, on a fixed port (the origin serve-media was told to allow)."""
    from playwright.sync_api import sync_playwright

    (page_root / "index.html").write_text(PAGE.replace("SRC", src).replace("TIME", repr((frame + 0.5) / fps)))
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(page_root))
    srv = http.server.ThreadingHTTPServer(("127.0.0.1", port), handler)
    threading.Thread(target=srv.serve_forever, daemon=True).start()
    try:
        with sync_playwright() as pw:
            b = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
            pg = b.new_page()
            pg.goto(f"http://127.0.0.1:{port}/index.html")
            pg.wait_for_function("document.title !== 'loading'", timeout=30_000)
            title, data = pg.title(), pg.evaluate("window.frame || null")
            pg.screenshot(path=str(page_root.parent / "serve-media.png"))
            b.close()
    finally:
        srv.shutdown()
        srv.server_close()
    return port, title, data


def test_an_ipv6_media_server_still_checks_the_host(tmp_path):
    """``serve-media --host ::1`` used to let every Host through (the check could not parse IPv6)."""
    from starlette.testclient import TestClient

    from v2c_data.review.media_server import media_app
    from v2c_data.review.server import listen_address

    (tmp_path / "a.webm").write_bytes(b"x" * 10)
    app = media_app(tmp_path, ["http://localhost:8080"], hosts=listen_address("::1").host_headers(8081))
    c = TestClient(app, base_url="http://[::1]:8081")
    assert c.get("/a.webm").status_code == 200
    assert c.get("/a.webm", headers={"host": "evil.example:8081"}).status_code == 403
