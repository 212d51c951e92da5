"""Screenshots of a recording as a reviewer sees it in Rerun's web viewer.

    python benchmarks/viewer_screenshot.py run.rrd [--out DIR] [--wait S] [--size WxH]

Serves the ``.rrd`` with the ``rerun`` CLI of rerun-sdk (``--serve-web``, on 127.0.0.1
only), opens the web viewer in headless Chromium with software GL (playwright-core, through
``viewer_screenshot.mjs`` beside this file) and writes ``DIR/viewer.png`` (the whole window)
and its four quarters (``viewer_<row>_<col>.png``) for reading small text; then stops the
server. Needs node, playwright-core (``NODE_PATH``, default /tmp/pw/node_modules) and a
Chromium (``CHROMIUM``, default /usr/bin/chromium). Software GL takes ~30-60 s to draw the
first frame: ``--wait`` (default 45 s) is how long the page gets before the screenshot.
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.parse
import urllib.request

HERE = os.path.dirname(os.path.abspath(__file__))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _wait_http(url: str, timeout: float) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        try:
            with urllib.request.urlopen(url, timeout=2):
                return
        except OSError:
            time.sleep(0.5)
    raise RuntimeError(f"the web viewer at {url} did not answer in {timeout:g} s")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("rrd", help="the recording (.rrd)")
    p.add_argument("--out", default="shots", help="folder for the PNGs (default ./shots)")
    p.add_argument("--wait", type=float, default=45.0, help="seconds before the screenshot")
    p.add_argument("--size", default="1600x1000", help="window size WxH (default 1600x1000)")
    args = p.parse_args(argv)
    if not os.path.isfile(args.rrd):
        p.error(f"{args.rrd}: no such file")
    width, height = (int(v) for v in args.size.lower().split("x"))
    rerun = shutil.which("rerun") or os.path.join(os.path.dirname(sys.executable), "rerun")
    node = shutil.which("node")
    if node is None:
        p.error("node is not installed")
    web, grpc = _free_port(), _free_port()
    # its own session, so the server and the viewer binary the rerun wrapper starts stop
    # together (the wrapper's child keeps the port when only the wrapper is ended)
    server = subprocess.Popen(
        [rerun, os.path.abspath(args.rrd), "--serve-web", "--bind", "127.0.0.1",
         "--web-viewer-port", str(web), "--port", str(grpc)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )  # fmt: skip
    try:
        _wait_http(f"http://127.0.0.1:{web}/", 60.0)
        relay = urllib.parse.quote(f"rerun+http://127.0.0.1:{grpc}/relay", safe="")
        url = f"http://127.0.0.1:{web}/?url={relay}"
        env = dict(os.environ)
        env.setdefault("NODE_PATH", "/tmp/pw/node_modules")
        cmd = [node, os.path.join(HERE, "viewer_screenshot.mjs"), url, args.out]
        cmd += [str(args.wait), str(width), str(height)]
        return subprocess.call(cmd, env=env)
    finally:
        os.killpg(server.pid, signal.SIGTERM)
        try:
            server.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(server.pid, signal.SIGKILL)


if __name__ == "__main__":
    sys.exit(main())
