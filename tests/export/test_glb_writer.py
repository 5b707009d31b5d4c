"""The .glb writer (:func:`treesway.export.gltf.glb_parts`): the same file as
pygltflib's own ``save_to_bytes`` of the same document, byte for byte, with
compact JSON; the file written from its parts equals the bytes."""

from __future__ import annotations

import json
import struct

import numpy as np
import pytest

from treesway.export import gltf
from treesway.export.glb import glb_bytes, glb_file_parts
from treesway.export.motion import bake
from treesway.export.options import GltfOptions
from treesway.export.write import export
from treesway.model import forest
from treesway.scene import Scene
from treesway.trees.presets import make_tree

g = pytest.importorskip("pygltflib")


@pytest.fixture(scope="module")
def motion():
    """Three small trees, two of them copies of one (shared meshes), turned."""
    a, b = make_tree("small", seed=1), make_tree("small", seed=2)
    model = forest([a, b, a], np.array([[0.0, 0, 0], [4.0, 0, 0], [0.0, 0, 4.0]]), yaw=np.array([0.0, 1.0, 2.0]),
                   name="clump")
    return bake(Scene(model), 0.5, 10.0, warmup_s=0.2)


def _pygltflib_file(b: gltf.Builder) -> bytes:
    """The file pygltflib writes for the builder's document and buffer."""
    blob = b.blob()
    b.doc.buffers = [g.Buffer(byteLength=len(blob))]
    b.doc.set_binary_blob(blob)
    return b"".join(b.doc.save_to_bytes())


@pytest.mark.parametrize("opt", [GltfOptions(), GltfOptions(quantize=False, keyframe_tolerance_m=0.0),
                                 GltfOptions(rig="nodes"), GltfOptions(leaves=False)],
                         ids=["compact", "float", "nodes", "no-leaves"])
def test_the_file_is_pygltflibs_byte_for_byte(motion, opt, monkeypatch):
    ref: list[bytes] = []
    own = gltf.Builder.glb

    def both(self):
        ref.append(_pygltflib_file(self))
        return own(self)

    monkeypatch.setattr(gltf.Builder, "glb", both)
    data, _ = glb_bytes(motion, opt)
    assert len(ref) == 1
    assert data == ref[0]


def test_json_is_compact_and_the_chunks_aligned(motion):
    data, _ = glb_bytes(motion, GltfOptions())
    magic, version, total = struct.unpack("<4sII", data[:12])
    assert (magic, version, total) == (b"glTF", 2, len(data))
    n_json, kind = struct.unpack("<I4s", data[12:20])
    assert kind == b"JSON" and n_json % 4 == 0
    text = data[20:20 + n_json].decode("utf-8")
    doc = json.loads(text)
    assert text.rstrip(" ") == json.dumps(doc, separators=(",", ":"))  # no indentation, no spaces
    n_bin, kind = struct.unpack("<I4s", data[20 + n_json:28 + n_json])
    assert kind == b"BIN\0" and n_bin == doc["buffers"][0]["byteLength"] and 28 + n_json + n_bin == len(data)
    assert all(v["byteOffset"] % 4 == 0 for v in doc["bufferViews"] if "byteOffset" in v)


def test_export_writes_the_parts(motion, tmp_path):
    parts, _ = glb_file_parts(motion, GltfOptions())
    res = export(motion, tmp_path / "clump.glb", GltfOptions())
    data = (tmp_path / "clump.glb").read_bytes()
    assert data == b"".join(parts) and res.size_bytes == len(data)
    assert [p.name for p in tmp_path.iterdir()] == ["clump.glb"]  # no temporary file left


def test_plain_equals_pygltflibs_asdict(motion):
    """The fast walk gives pygltflib's dict (then the same JSON), extras and
    extensions included."""
    doc = g.GLTF2(asset=g.Asset(version="2.0"), extensionsUsed=["KHR_mesh_quantization"],
                  nodes=[g.Node(name="a", extras={"x": [1, 2.5, {"y": None}], "e": {}}, rotation=[0, 0, 0, 1]),
                         g.Node(mesh=0, extensions={"EXT_x": {}})],
                  meshes=[g.Mesh(primitives=[g.Primitive(attributes=g.Attributes(POSITION=0, TEXCOORD_0=1),
                                                         targets=[g.Attributes(POSITION=2)])], weights=[0.5])])
    assert gltf.document_json(doc) == doc.gltf_to_json(separators=(",", ":"), indent=None).encode("utf-8")


def test_trees_on_threads_are_the_trees_in_turn(motion, monkeypatch):
    """The trees' work (joints, meshes, flutter targets, keyframes) computed
    on threads, two at a time ahead of the one written, gives the file that
    computing each in turn gives, byte for byte."""
    from treesway.export import skinned

    ahead, _ = glb_bytes(motion, GltfOptions())
    made = []
    real = skinned.TreesAhead.__init__

    def in_turn(self, work, n, depth):
        made.append((n, depth))
        real(self, work, n, 0)

    monkeypatch.setattr(skinned.TreesAhead, "__init__", in_turn)
    data, _ = glb_bytes(motion, GltfOptions())
    assert len(made) == 1 and made[0][0] == 3  # the three trees (one a copy)
    assert data == ahead


def test_bounds_are_each_components_min_and_max():
    """An accessor's min/max read over each component's own copy (integers:
    the compact file's byte morph targets; floats without zeros: positions)
    are the columns' min and max, and floats with zeros of both signs keep
    what the reduction over the columns keeps, bit for bit."""
    rng = np.random.default_rng(4)
    b = gltf.Builder(g.GLTF2())
    signed_zeros = rng.normal(size=(300, 3)).astype(np.float32)
    signed_zeros[::7, 0], signed_zeros[3::7, 0] = 0.0, -0.0
    signed_zeros[:, 1] = np.where(rng.random(300) < 0.5, 0.0, -0.0)
    for arr, kind in ((rng.integers(-127, 128, (500, 3)).astype(np.int8), g.VEC3),
                      (rng.integers(0, 65535, (40, 4)).astype(np.uint16), g.VEC4),
                      (rng.integers(0, 255, 9).astype(np.uint8), g.SCALAR),
                      (rng.normal(size=(1000, 3)).astype(np.float32), g.VEC3), (signed_zeros, g.VEC3)):
        acc = b.doc.accessors[b.array(arr, kind, minmax=True)]
        cols = arr.reshape(arr.shape[0], -1)
        lo, hi = np.array(acc.min), np.array(acc.max)
        np.testing.assert_array_equal(lo.view(np.uint64), cols.min(axis=0).astype(np.float64).view(np.uint64))
        np.testing.assert_array_equal(hi.view(np.uint64), cols.max(axis=0).astype(np.float64).view(np.uint64))


def test_the_file_leaves_the_collector_as_it_was(motion):
    """The file's document is made with the cyclic collector paused, which
    is then given back as it was, on or off, also when the export fails."""
    import gc

    from treesway.export import skinned

    seen = []
    real = skinned._skin_trees

    def spy(*args):
        seen.append(gc.isenabled())
        return real(*args)

    assert gc.isenabled()
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(skinned, "_skin_trees", spy)
        glb_bytes(motion, GltfOptions())
    assert seen == [False] and gc.isenabled()  # paused for the trees, given back
    doc = g.GLTF2(asset=g.Asset(version="2.0"), nodes=[g.Node(name="a")])
    text = gltf.document_json(doc)
    assert gc.isenabled()
    gc.disable()
    try:
        assert gltf.document_json(doc) == text and not gc.isenabled()
    finally:
        gc.enable()
    with pytest.raises(RuntimeError), gltf.collector_paused():
        assert not gc.isenabled()
        raise RuntimeError("stop")
    assert gc.isenabled()


def test_leaf_colours_from_a_given_albedo_are_the_colours():
    from treesway.export import mesh

    model = forest([make_tree("small", seed=1), make_tree("small", seed=2)], np.array([[0.0, 0, 0], [4.0, 0, 0]]))
    np.testing.assert_array_equal(mesh.leaf_colors(model, albedo=mesh.leaf_albedo(model)), mesh.leaf_colors(model))


@pytest.mark.parametrize("kw, frag", [
    ({"rig": "bad"}, "rig: got 'bad', expected one of skin, nodes"),
    ({"rig": "NODES"}, "rig: got 'NODES'"),
    ({"tube_sides": 0}, "tube_sides: got 0, expected"),
    ({"tube_sides": -4}, "tube_sides: got -4"),
    ({"tube_sides": 2}, "tube_sides: got 2"),
    ({"keyframe_tolerance_m": float("nan")}, "keyframe_tolerance_m: got nan"),
    ({"keyframe_tolerance_m": float("inf")}, "keyframe_tolerance_m: got inf"),
    ({"keyframe_tolerance_m": -1.0}, "keyframe_tolerance_m: got -1"),
    ({"flutter_targets": 1000}, "flutter_targets: got 1000"),
    ({"flutter_targets": -1}, "flutter_targets: got -1"),
    ({"flutter_targets": 2.5}, "flutter_targets: got 2.5"),
    ({"max_joints": 0}, "max_joints: got 0"),
    ({"compress": "zip"}, "compress: got 'zip'"),
    ({"leaves": "no"}, "leaves: got 'no', expected True or False"),
])
def test_gltf_options_out_of_bounds_are_one_line(kw, frag):
    """The command line's bounds hold for the options built in Python (a rig
    'bad' wrote a skinned rig, tube_sides 0 and a NaN tolerance failed in the
    JSON writer, 1000 flutter targets were written for a 16-frame clip)."""
    from treesway import ParameterError

    with pytest.raises(ParameterError) as e:
        GltfOptions(**kw)
    assert frag in str(e.value) and "\n" not in str(e.value)


def test_gltf_options_store_the_types_they_name():
    opt = GltfOptions(flutter_targets=4.0, tube_sides=12.0, max_joints=64.0, keyframe_tolerance_m=0)
    assert (type(opt.flutter_targets), type(opt.tube_sides), type(opt.max_joints)) == (int, int, int)
    assert isinstance(opt.keyframe_tolerance_m, float) and opt == GltfOptions(flutter_targets=4, tube_sides=12,
                                                                               max_joints=64, keyframe_tolerance_m=0.0)


@pytest.mark.parametrize("seconds, fps, frag", [(1.0, 5000.0, "fps: got 5000, expected at most 1000 frames/s"),
                                                (0.5, 1.0, "seconds: got 0.5 s, expected at least one frame"),
                                                (2000.0, 1000.0, "2000001 frames, expected at most 1000000")])
def test_a_bake_asked_in_python_has_the_command_lines_bounds(seconds, fps, frag):
    """``bake``/``save`` in Python took 5000 frames/s (an export that looked
    hung: the flutter's frames x frames products) and clips shorter than a
    frame (an error about dt); they refuse as ``treesway export`` does, before
    any work."""
    from treesway import ParameterError
    from treesway.export.motion import plan

    with pytest.raises(ParameterError) as e:
        plan(seconds, fps)
    assert "--" not in str(e.value)  # Python's names (it named the command line's flags)
    assert frag in str(e.value) and "\n" not in str(e.value)
    scene = Scene.from_preset("small")
    with pytest.raises(ParameterError):
        bake(scene, seconds, fps, warmup_s=0)
    assert scene.time == 0.0
