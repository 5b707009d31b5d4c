"""Make the pictures of docs/export.md: each export format loaded in a viewer.

    npm ci --prefix tools                     # three.js and playwright-core
    apt-get install chromium                  # Debian's; or CHROMIUM=/path/to/chrome
    .venv/bin/python scripts/export_pictures.py [--out docs/images]

Exports the ``paper`` tree (2 s at 30 fps) as a skinned .glb, a ``--rig
nodes`` .glb and a VAT set (256 pieces) into a temporary folder, serves the
repository over HTTP on 127.0.0.1, opens ``examples/gltf/`` and
``examples/vat/`` in headless Chromium (three.js, software WebGL) at t = 1 s
and saves screenshots (palette PNGs under 300 kB). USD: ``usdrecord`` is
used when it is on PATH (the ``usd-core`` wheels do not ship it).
"""

from __future__ import annotations

import argparse
import functools
import http.server
import json
import shutil
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
W, H = 640, 480


def run(cmd: list[str]) -> str:
    print("+", " ".join(cmd), flush=True)
    return subprocess.run(cmd, check=True, capture_output=True, text=True).stdout


def shrink(png: Path) -> None:
    """Re-save as a 256-colour palette PNG (the pictures must stay small)."""
    try:
        from PIL import Image
    except ImportError:
        return
    Image.open(png).convert("RGB").quantize(256, dither=Image.Dither.NONE).save(png, optimize=True)


class QuietHandler(http.server.SimpleHTTPRequestHandler):
    def log_message(self, format, *args):  # noqa: A002 - the base class's name
        pass


def serve(root: Path) -> http.server.ThreadingHTTPServer:
    """A static HTTP server for ``root`` on 127.0.0.1 (a free port), in a thread."""
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), functools.partial(QuietHandler, directory=str(root)))
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return server


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "docs" / "images"))
    ap.add_argument("--preset", default="paper")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    treesway = str(Path(sys.executable).with_name("treesway"))
    work = Path(tempfile.mkdtemp(prefix="pictures-", dir=ROOT))  # served with the repository
    try:
        clip = ["--preset", args.preset, "--seconds", "2", "--fps", "30", "--warmup", "2", "--quiet"]
        run([treesway, "export", *clip, "-o", str(work / "tree.glb")])
        run([treesway, "export", *clip, "--rig", "nodes", "-o", str(work / "nodes.glb")])
        run([treesway, "export", *clip, "-o", str(work / "tree.vat")])
        server = serve(ROOT)
        base = f"http://127.0.0.1:{server.server_address[1]}"
        rel = f"../../{work.name}"
        shots = [
            (f"{base}/examples/gltf/?glb={rel}/tree.glb&t=1&w={W}&h={H}", out / "export_glb.png"),
            (f"{base}/examples/gltf/?glb={rel}/tree.glb&t=1&w={W}&h={H}&zoom=3&look=0.6", out / "export_glb_close.png"),
            (f"{base}/examples/gltf/?glb={rel}/nodes.glb&t=1&w={W}&h={H}", out / "export_glb_nodes.png"),
            (f"{base}/examples/vat/?set={rel}/tree.vat/&t=1&w={W}&h={H}", out / "export_vat.png"),
        ]
        cmd = ["node", str(ROOT / "tools" / "shoot.mjs")]
        for url, png in shots:
            cmd += [url, str(png)]
        report = run(cmd)
        server.shutdown()
        for line in report.splitlines():
            if line.startswith("{"):
                r = json.loads(line)
                shrink(Path(r["out"]))
                print(f"{r['out']}: {r['title']}, {Path(r['out']).stat().st_size} bytes")
        usdrecord = shutil.which("usdrecord")
        if usdrecord:
            run([treesway, "export", *clip, "-o", str(work / "tree.usdc")])
            run([usdrecord, "--frames", "30", "--imageWidth", str(W), str(work / "tree.usdc"),
                 str(out / "export_usd.png")])
            shrink(out / "export_usd.png")
        else:
            print("usdrecord is not on PATH (the usd-core wheels do not ship it): no USD picture")
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
