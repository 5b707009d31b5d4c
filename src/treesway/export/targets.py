"""Engine targets (``treesway export --target``): the axes, handedness and
units a VAT set's textures are written in, the import settings each engine
needs, and the Godot 3 fallback of the skinned ``.glb``.

A VAT shader reads its textures and its pivot UVs as raw numbers: nothing
converts them on import, so they must already be in the engine's space. The
set's mesh (``NAME_mesh.glb``) stays glTF (right-handed, Y up, metres): an
engine's glTF importer converts its vertices into the engine's space the same
way (:data:`TARGETS`), so that a played vertex is the Houdini one in the
engine's space. With ``p_engine = s M p`` (``M`` the axis matrix, ``s`` the
unit scale) the shader's rotation is ``M R M^T``: for a quaternion ``(v, w)``
it is ``(det(M) M v, w)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class Target:
    """One engine's conventions.

    Attributes:
        name: the ``--target`` value.
        engine: the engine's name.
        axes: the 3 x 3 matrix ``M`` from glTF/Houdini axes to the engine's.
        scale: engine units per metre.
        axis_system: in words.
        importer: what the engine's glTF importer does to a mesh's vertices
            (the same ``s M``), in words.
    """

    name: str
    engine: str
    axes: tuple[tuple[float, ...], ...]
    scale: float
    axis_system: str
    importer: str

    @property
    def matrix(self) -> F64:
        return np.array(self.axes, np.float64)

    def point(self, p: F64) -> F64:
        """Positions (..., 3) from glTF metres to the engine's space and units."""
        return self.scale * np.asarray(p, np.float64) @ self.matrix.T

    def direction(self, d: F64) -> F64:
        """Directions (normals, axes) (..., 3): the axis change, no scale."""
        return np.asarray(d, np.float64) @ self.matrix.T

    def quaternion(self, q: F64) -> F64:
        """Rotations (..., 4) ``(x, y, z, w)``: the quaternion of ``M R M^T``."""
        q = np.asarray(q, np.float64)
        m = self.matrix
        out = np.empty_like(q)
        out[..., :3] = np.linalg.det(m) * (q[..., :3] @ m.T)
        out[..., 3] = q[..., 3]
        return out


HOUDINI = Target("houdini", "Houdini", ((1, 0, 0), (0, 1, 0), (0, 0, 1)), 1.0,
                 "right-handed Y-up (glTF), metres", "none: glTF's axes and units are Houdini's")
UNITY = Target("unity", "Unity", ((-1, 0, 0), (0, 1, 0), (0, 0, 1)), 1.0,
               "left-handed Y-up (Unity), metres: x negated",
               "Unity's glTF importers (glTFast, UnityGLTF) and its FBX importer negate x")
UNREAL = Target("unreal", "Unreal Engine", ((1, 0, 0), (0, 0, 1), (0, 1, 0)), 100.0,
                "left-handed Z-up (Unreal), centimetres: (x, z, y) x 100",
                "Unreal's glTF importer swaps y and z and scales metres to centimetres")
TARGETS = {t.name: t for t in (HOUDINI, UNITY, UNREAL)}
"""The VAT targets; the default is ``houdini`` (the layout of Labs' own files)."""
GODOT = "godot"
"""The ``.glb`` target: Godot 3's fallback (:func:`godot_options`)."""
ALL = (*TARGETS, GODOT)


def vat_target(name: str) -> Target:
    """The VAT target of that name (ValueError for another)."""
    if name not in TARGETS:
        raise ValueError(f"target: got {name!r}, expected one of {', '.join(TARGETS)}")
    return TARGETS[name]


def output_name(ext: str) -> str:
    """An output kind as a message names it: ``a .usda output``, ``a NAME/ folder output``."""
    return {"/": "a NAME/ folder output", ".vat": "a NAME.vat/ output"}.get(ext, f"a {ext} output")


def check_target(target: str | None, ext: str, compress: str = "none", name: str = "target",
                 compress_name: str = "compress", rig: str = "skin") -> None:
    """A ParameterError, before anything is baked, for an unknown target or
    one that does not apply to an ``ext`` output: ``houdini``, ``unity`` and
    ``unreal`` are for a VAT set (an engine's glTF or USD importer converts a
    file's axes and units itself), ``godot`` for a ``.glb`` (and not with
    meshopt compression, which Godot 3 does not read)."""
    from treesway.validate import ParameterError, choice

    if target is None:
        return
    choice(name, target, ALL)
    if target in TARGETS and ext != ".vat":
        raise ParameterError(f"{name}: {target} is a VAT target (NAME.vat/ output), got {output_name(ext)} (an "
                             "engine's glTF or USD importer converts a file's axes and units itself)")
    if target == GODOT and ext != ".glb":
        raise ParameterError(f"{name}: godot is for a skinned .glb (Godot 3's fallback), got {output_name(ext)}")
    if target == GODOT and rig != "skin":
        raise ParameterError(f"{name}: godot is for a skinned .glb (Godot 3's fallback), got a .glb with the {rig} "
                             "rig (--rig nodes has no skin to fall back from)")
    if target == GODOT and compress != "none":
        raise ParameterError(f"{name}: godot cannot be combined with {compress_name} {compress} (Godot 3 does not "
                             "read EXT_meshopt_compression)")


def godot_options(opt):
    """``opt`` (a :class:`~treesway.export.options.GltfOptions`) as Godot 3
    draws it: no leaf-flutter morph targets (Godot 3.2.3 draws morph targets
    on a skinned mesh displaced, leaves metres from their branches) and no
    quantisation (float positions, normals and rotations: what
    ``--no-quantize --flutter-targets 0`` writes)."""
    from dataclasses import replace

    return replace(opt, flutter_targets=0, quantize=False)


def import_settings(target: Target, name: str, data: dict) -> dict:
    """What an engine needs to play the VAT set ``name``: the texture and mesh
    import settings and the material's values, from its ``NAME_data.json``
    ``data`` (written in the target's space)."""
    textures = [f"{name}_pos.exr", f"{name}_pos2.exr", f"{name}_rot.exr"]
    bmin = [data[f"Bound Min {a}"] for a in "XYZ"]
    bmax = [data[f"Bound Max {a}"] for a in "XYZ"]
    material = {
        "frame_count": data["Frame Count"], "fps": data["Houdini FPS"], "number_of_pieces": data["Number of Pieces"],
        "bound_min": bmin, "bound_max": bmax,
        "texture_width": data["texture_width"], "texture_height": data["texture_height"],
        "rows_per_frame": data["rows_per_frame"],
        "positions_require_two_textures": True, "hdr": True, "interframe_interpolation": True,
    }
    out: dict = {
        "target": target.name, "engine": target.engine, "axis_system": target.axis_system,
        "from_gltf": {"matrix": [list(r) for r in target.axes], "scale": target.scale,
                      "rule": "p_engine = scale * matrix @ p_gltf (positions); rotations matrix R matrix^T"},
        "mesh": {"file": f"{name}_mesh.glb", "importer": target.importer},
        "textures": {"files": textures, "srgb": False, "compression": "none (uncompressed half float RGBA)",
                     "filter": "point (nearest)", "mipmaps": False, "non_power_of_two": "keep the size (no scaling)",
                     "wrap": "clamp"},
        "material": material,
    }
    if target is UNITY:
        out["textures"]["unity_texture_importer"] = {
            "textureType": "Default", "sRGBTexture": False, "mipmapEnabled": False, "filterMode": "Point",
            "wrapMode": "Clamp", "npotScale": "None", "textureCompression": "Uncompressed", "format": "RGBAHalf"}
        out["mesh"]["settings"] = {"mesh_compression": "off", "weld_or_optimise_vertices": False,
                                   "uv_sets": "TEXCOORD_0..3 as UV0..UV3", "normals": "import"}
        out["material"]["unity_material"] = data["unity_material"]
    elif target is UNREAL:
        out["textures"]["unreal_texture"] = {
            "CompressionSettings": "TC_HDR (RGBA16F, uncompressed)", "SRGB": False,
            "MipGenSettings": "TMGS_NoMipmaps", "Filter": "TF_Nearest", "PowerOfTwoMode": "None",
            "AddressX": "TA_Clamp", "AddressY": "TA_Clamp", "NeverStream": True}
        out["mesh"]["settings"] = {"bUseFullPrecisionUVs": True, "bGenerateLightmapUVs": False,
                                   "bRecomputeNormals": False, "bRecomputeTangents": False,
                                   "bRemoveDegenerates": False,
                                   "why": "the pivots and texel addresses are in the UVs: 16-bit UVs would move a "
                                          "pivot of 10 m (1000 cm) by up to 0.25 cm and generated lightmap UVs "
                                          "would take a UV channel"}
    return out


def import_markdown(settings: dict) -> str:
    """The settings of :func:`import_settings` for a person."""
    s = settings
    m = s["material"]
    tex = s["textures"]
    lines = [
        f"# Importing this VAT set into {s['engine']}",
        "",
        f"Written by treesway for `--target {s['target']}`: textures and pivots in {s['axis_system']} "
        f"(`p = {s['from_gltf']['scale']:g} * M p_gltf`, M = {s['from_gltf']['matrix']}).",
        "",
        f"## Mesh: `{s['mesh']['file']}`",
        "",
        f"Import it with the engine's glTF importer, which converts its vertices the same way "
        f"({s['mesh']['importer']}).",
        "",
    ]
    for k, v in s["mesh"].get("settings", {}).items():
        lines.append(f"- {k}: {v}")
    lines += ["", "## Data textures: " + ", ".join(f"`{f}`" for f in tex["files"]), "",
              f"- sRGB: {'on' if tex['srgb'] else 'off'}", f"- compression: {tex['compression']}",
              f"- filtering: {tex['filter']}", f"- mip maps: {'on' if tex['mipmaps'] else 'off'}",
              f"- non-power-of-two: {tex['non_power_of_two']}", f"- wrap: {tex['wrap']}"]
    for key in ("unity_texture_importer", "unreal_texture"):
        if key in tex:
            lines += ["", f"As the importer's properties ({key}):", ""]
            lines += [f"- {k}: {v}" for k, v in tex[key].items()]
    lines += ["", "## Material", "", "| value | |", "|---|---|"]
    for k, v in m.items():
        if k != "unity_material":
            lines.append(f"| {k} | {v} |")
    if "unity_material" in m:
        lines += ["", "The Labs Unity material's properties:", "", "| property | value |", "|---|---|"]
        lines += [f"| `{k}` | {v} |" for k, v in m["unity_material"].items()]
    return "\n".join(lines) + "\n"
