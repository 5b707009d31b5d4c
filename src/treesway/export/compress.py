"""``--compress meshopt``: a ``.glb`` repacked with ``EXT_meshopt_compression``
by gltfpack (meshoptimizer's command-line tool, the ``gltfpack`` npm
package; ``npm ci --prefix tools`` installs it beside the other checks).

gltfpack runs with the options that keep what treesway wrote: float
positions (``-vpf``: the mesh bounds stay the tree's, see
:mod:`treesway.export.skinned`) and texture coordinates (``-vtf``: no
``KHR_texture_transform`` needed), 16-bit rotations (``-ar 16``, as the
compact file's), translations at 24 bits, no resampling of the keyframes
(``-af 0``), constant tracks, named nodes, materials and extras kept (the
joints ``branch_<i>``, the wind data, the leaf materials' mip factors).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from pathlib import Path

from treesway.validate import ParameterError

from .targets import output_name

COMPRESSIONS = ("none", "meshopt")
GLTFPACK_ARGS = ("-cc", "-ce", "ext", "-vpf", "-vtf", "-ar", "16", "-at", "24", "-af", "0", "-ac",
                 "-kn", "-km", "-ke")
INSTALL = "npm ci --prefix tools in a treesway checkout, or npm install -g gltfpack"


def gltfpack_command() -> list[str] | None:
    """The command that runs gltfpack: ``$TREESWAY_GLTFPACK`` (a program, or
    the npm package's ``cli.js``), ``gltfpack`` on the PATH, or the copy in
    the checkout's ``tools/node_modules``; None when there is none."""
    node = shutil.which("node")

    def command(p: str | os.PathLike) -> list[str] | None:
        p = str(p)
        if p.endswith(".js"):
            return [node, p] if node and os.path.isfile(p) else None
        return [p] if shutil.which(p) else None

    env = os.environ.get("TREESWAY_GLTFPACK")
    if env:
        return command(env)
    on_path = shutil.which("gltfpack")
    if on_path:
        return [on_path]
    return command(Path(__file__).resolve().parents[3] / "tools" / "node_modules" / "gltfpack" / "cli.js")


def check_compress(compress: str, ext: str, name: str = "compress") -> None:
    """A ParameterError, before anything is baked, for an unknown
    compression, one asked of a file that is not ``.glb``, or gltfpack
    missing."""
    from treesway.validate import choice

    choice(name, compress, COMPRESSIONS)
    if compress == "none":
        return
    if ext != ".glb":
        raise ParameterError(f"{name}: {compress} compresses .glb output only, got {output_name(ext)}")
    if gltfpack_command() is None:
        raise ParameterError(f"{name}: {compress} needs gltfpack, which is not installed ({INSTALL})")


def meshopt(data: bytes, name: str = "compress") -> bytes:
    """``data`` (a .glb) repacked by gltfpack with ``EXT_meshopt_compression``."""
    cmd = gltfpack_command()
    if cmd is None:
        raise ParameterError(f"{name}: meshopt needs gltfpack, which is not installed ({INSTALL})")
    with tempfile.TemporaryDirectory(prefix="treesway-gltfpack-") as tmp:
        src, dst = Path(tmp) / "in.glb", Path(tmp) / "out.glb"
        src.write_bytes(data)
        proc = subprocess.run([*cmd, "-i", str(src), "-o", str(dst), *GLTFPACK_ARGS], capture_output=True, text=True)
        if proc.returncode != 0 or not dst.is_file():
            last = (proc.stderr or proc.stdout).strip().splitlines()
            raise RuntimeError(f"{name}: gltfpack failed (exit {proc.returncode}): {last[-1] if last else 'no output'}")
        return keep_mesh_names(data, dst.read_bytes())


def _glb_json(data: bytes) -> tuple[dict, bytes]:
    """A .glb's JSON and the chunks after it."""
    import json
    import struct

    n = struct.unpack_from("<I", data, 12)[0]
    return json.loads(data[20:20 + n]), data[20 + n:]


def keep_mesh_names(before: bytes, after: bytes) -> bytes:
    """``after`` (gltfpack's repack of ``before``) with the meshes' names of
    ``before`` put back: gltfpack drops them (it keeps named nodes), and
    engines name imported meshes after them (``small_bark``, ``small_leaves``).
    A mesh takes the name its node's mesh had; ``after`` as it is when the
    nodes do not match."""
    import json

    old, _ = _glb_json(before)
    new, rest = _glb_json(after)
    named = {nd.get("name"): old["meshes"][nd["mesh"]].get("name")
             for nd in old.get("nodes", []) if "mesh" in nd and nd.get("name")}
    changed = False
    for nd in new.get("nodes", []):
        mesh_name = named.get(nd.get("name"))
        if "mesh" in nd and mesh_name and not new["meshes"][nd["mesh"]].get("name"):
            new["meshes"][nd["mesh"]]["name"] = mesh_name
            changed = True
    if not changed:
        return after
    from .gltf import glb_head

    return b"".join(glb_head(json.dumps(new, separators=(",", ":")).encode(), len(rest))) + rest
