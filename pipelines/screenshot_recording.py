"""Screenshot a .rrd recording as a user sees it when opening it in the rerun viewer.

Serves the recording with ``rerun --serve-web`` on loopback, opens rerun's web viewer in
headless Chromium (Debian's ``chromium`` driven by PyPI's ``playwright``, software
rendering), waits for the viewer to load and play, and saves a PNG, losslessly compressed (every
pixel's colour as the viewer drew it: a palette reduction greyed small legend patches).
Each step is reported on stderr as it starts, the waits with a countdown.

Usage::

    python pipelines/screenshot_recording.py REC.rrd -o PNG [--seconds-to-wait N]
        [--timeline-frame F] [--width W --height H]

Needs: ``apt-get install chromium`` and ``pip install playwright`` (neither is a project
dependency; playwright drives the system's chromium, its own browser download is not
used).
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
from pathlib import Path

CHROMIUM_FLAGS = [
    "--no-sandbox", "--enable-unsafe-swiftshader", "--use-angle=swiftshader",
    "--disable-quic", "--no-first-run", "--disable-background-networking",
    "--disable-component-update", "--disable-sync",
]


# where the collapsed time panel's controls sit (CSS pixels, rerun 0.41 web viewer)
TIME_BAR_FROM_BOTTOM = 14
PAUSE_X = 26
TIME_FIELD_FROM_RIGHT = 50
SEEK_SETTLE_S = 12.0  # time for the viewer to decode the video frame after a seek


class ScreenshotError(RuntimeError):
    """A missing tool or a failed step; the message says which and how to fix it."""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _wait_port(port: int, timeout: float, proc: subprocess.Popen) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if proc.poll() is not None:
            raise ScreenshotError(f"rerun --serve-web exited with status {proc.returncode}")
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.5):
                return
        except OSError:
            time.sleep(0.3)
    raise ScreenshotError(f"rerun web viewer did not open port {port} within {timeout:.0f} s")


def _find_chromium(path: str | None) -> str:
    if path is not None:
        if os.path.isfile(path) and os.access(path, os.X_OK):
            return path
        raise ScreenshotError(f"{path}: no chromium executable there")
    for cand in ["/usr/bin/chromium", shutil.which("chromium"),
                 shutil.which("chromium-browser")]:
        if cand and os.path.isfile(cand) and os.access(cand, os.X_OK):
            return cand
    raise ScreenshotError("chromium not found: install it with `apt-get install -y chromium` "
                          "or pass --chromium PATH")


def _find_rerun() -> str:
    exe = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
    if not os.path.isfile(exe):
        raise ScreenshotError("the `rerun` command (rerun-sdk) was not found on PATH")
    return exe


def _seek(page, width: int, height: int, frame: int) -> None:
    """Pause the viewer and type ``frame`` into the time panel's current-time field.

    ``rerun --serve-web`` does not implement the viewer-control service that
    ``rerun.experimental.ViewerClient.set_time`` needs, and the ``#when=`` URL fragment is
    for server datasets, so this drives the viewer's own controls: the pause button at the
    left of the (collapsed) time panel's bar and the time field at its right end, both
    on the window's bottom edge.
    """
    bar_y = height - TIME_BAR_FROM_BOTTOM
    page.mouse.click(PAUSE_X, bar_y)
    page.wait_for_timeout(500)
    page.mouse.dblclick(width - TIME_FIELD_FROM_RIGHT, bar_y)
    page.wait_for_timeout(300)
    page.keyboard.press("Control+A")
    page.keyboard.type(str(frame))
    page.keyboard.press("Enter")


def _progress(text: str) -> None:
    """One progress line on stderr, at once."""
    print(f"screenshot_recording: {text}", file=sys.stderr, flush=True)


def _wait(page, seconds: float, what: str) -> None:
    """Wait ``seconds`` in the page, saying so every 5 s."""
    end = time.monotonic() + seconds
    while (left := end - time.monotonic()) > 0:
        _progress(f"{what}: {left:.0f} s left")
        page.wait_for_timeout(min(5.0, left) * 1000.0)


def _optimise_png(src: Path, dst: Path) -> None:
    """Re-save ``src`` as ``dst`` with the best lossless PNG compression; the colours
    stay exact (no palette)."""
    try:
        from PIL import Image
    except ImportError:
        Image = None
    if Image is not None:
        Image.open(src).convert("RGB").save(dst, optimize=True)
        return
    import cv2
    img = cv2.imread(str(src), cv2.IMREAD_COLOR)
    if img is None:
        raise ScreenshotError(f"{src}: chromium wrote an unreadable PNG")
    cv2.imwrite(str(dst), img, [cv2.IMWRITE_PNG_COMPRESSION, 9])


def screenshot(rrd: str | os.PathLike, png: str | os.PathLike, *, seconds_to_wait: float = 25.0,
               timeline_frame: int | None = None, width: int = 1600, height: int = 1000,
               chromium: str | None = None, optimise: bool = True,
               theme: str = "dark") -> Path:
    """Render ``rrd`` in rerun's web viewer (headless Chromium) and save a PNG at ``png``.

    Parameters
    ----------
    rrd : path-like
        The recording (its stored blueprint is the layout shown).
    png : path-like
        The output PNG.
    seconds_to_wait : float
        Time given to the wasm viewer to load, decode and play before the shot.
    timeline_frame : int, optional
        When given, the viewer is paused with its time cursor at this value of the
        ``frame`` timeline before the shot (through ``rerun.experimental.ViewerClient``
        on the same gRPC proxy the web viewer reads from).
    width, height : int
        Browser viewport in CSS pixels (the PNG has this size).
    """
    rrd = Path(rrd).resolve()
    png = Path(png)
    if not rrd.is_file():
        raise ScreenshotError(f"{rrd}: no such recording")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError as exc:
        raise ScreenshotError("playwright is not installed: `pip install playwright` "
                              "(the browser comes from Debian's chromium package)") from exc
    chrome = _find_chromium(chromium)
    rerun_exe = _find_rerun()
    web_port, grpc_port = _free_port(), _free_port()
    cmd = [rerun_exe, "--serve-web", "--web-viewer-port", str(web_port), "--port",
           str(grpc_port), str(rrd)]
    # its own process group (session), ended as a whole below
    _progress(f"serving {rrd.name} with rerun --serve-web (ports {web_port}, {grpc_port})")
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    try:
        _wait_port(web_port, 60.0, proc)
        _wait_port(grpc_port, 60.0, proc)
        grpc_url = f"rerun+http://127.0.0.1:{grpc_port}/proxy"
        proxy = urllib.parse.quote(grpc_url, safe="")
        url = f"http://127.0.0.1:{web_port}/?url={proxy}&renderer=webgl"
        png.parent.mkdir(parents=True, exist_ok=True)
        raw = png.with_name(png.stem + ".raw.png") if optimise else png
        with sync_playwright() as pw:
            _progress(f"starting {chrome} (headless)")
            browser = pw.chromium.launch(executable_path=chrome, headless=True,
                                         args=CHROMIUM_FLAGS)
            try:
                page = browser.new_page(viewport={"width": width, "height": height},
                                        color_scheme=theme)
                _progress("opening the web viewer")
                page.goto(url, wait_until="load", timeout=60_000)
                _wait(page, seconds_to_wait, "loading the viewer and the recording")
                if timeline_frame is not None:
                    _progress(f"moving the time cursor to frame {int(timeline_frame)}")
                    _seek(page, width, height, int(timeline_frame))
                    _wait(page, SEEK_SETTLE_S, "decoding the video frame")
                _progress("taking the screenshot")
                page.screenshot(path=str(raw))
            finally:
                browser.close()
        if optimise:
            _optimise_png(raw, png)
            raw.unlink()
        return png
    finally:
        try:
            os.killpg(proc.pid, signal.SIGTERM)
            proc.wait(timeout=10)
        except (ProcessLookupError, subprocess.TimeoutExpired):
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("rrd", help="the .rrd recording")
    p.add_argument("-o", "--output", required=True, help="output PNG")
    p.add_argument("--seconds-to-wait", type=float, default=25.0,
                   help="time for the web viewer to load before the shot (default 25)")
    p.add_argument("--timeline-frame", type=int, default=None,
                   help="move the time cursor to this 'frame' value before the shot")
    p.add_argument("--width", type=int, default=1600)
    p.add_argument("--height", type=int, default=1000)
    p.add_argument("--chromium", default=None, help="chromium executable (/usr/bin/chromium)")
    p.add_argument("--theme", choices=["dark", "light"], default="dark",
                   help="the browser's colour scheme, which the viewer follows (default dark)")
    p.add_argument("--no-optimise", action="store_true",
                   help="keep chromium's PNG as written (else re-compressed, losslessly)")
    args = p.parse_args(argv)
    try:
        out = screenshot(args.rrd, args.output, seconds_to_wait=args.seconds_to_wait,
                         timeline_frame=args.timeline_frame, width=args.width,
                         height=args.height, chromium=args.chromium,
                         optimise=not args.no_optimise, theme=args.theme)
    except ScreenshotError as exc:
        print(f"screenshot_recording: error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {out} ({out.stat().st_size / 1024:.0f} KB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
