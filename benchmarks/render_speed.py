"""Render speed: frames per second of the scene renderer at 720p and 1080p (a table).

    python benchmarks/render_speed.py [--frames N] [--scenes a b ...]

Times ``SceneRenderer.render_frame`` (draw, distortion, blur, lighting, noise; not the
encoding) and, separately, the H.264 encoding of the same frames, on this machine.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from measurements import Section, add_write_flag  # noqa: E402

from vision_artic.render.scene import RenderSettings, SceneRenderer, simulate_scene  # noqa: E402
from vision_artic.render.video import VideoWriter  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--scenes", nargs="*", default=["table_on_floor", "cabinet"])
    ap.add_argument("--supersample", type=int, default=2)
    add_write_flag(ap)
    args = ap.parse_args()
    page = Section("render_speed", args, markdown=True)
    print("| scene | size | supersample | render fps | encode fps | setup s |")
    print("|---|---|---|---|---|---|")
    for scene in args.scenes:
        for w, h in ((1280, 720), (1920, 1080)):
            st = RenderSettings(width=w, height=h, seconds=10.0, supersample=args.supersample)
            sim = simulate_scene(scene, st)
            t0 = time.perf_counter()
            r = SceneRenderer(sim, st)
            setup = time.perf_counter() - t0
            frames = list(range(60, 60 + args.frames))
            t0 = time.perf_counter()
            imgs = [r.render_frame(f)[0] for f in frames]
            t_render = time.perf_counter() - t0
            with tempfile.TemporaryDirectory() as d:
                t0 = time.perf_counter()
                with VideoWriter(Path(d) / "v.mp4", w, h, st.fps) as vw:
                    for im in imgs:
                        vw.write(im)
                t_enc = time.perf_counter() - t0
            print(f"| {scene} | {w}x{h} | {args.supersample} | {len(frames) / t_render:.1f} | "
                  f"{len(frames) / t_enc:.1f} | {setup:.1f} |", flush=True)
    print(f"\nload average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    page.write()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
