"""USD for film: model kinds, component assets and instancing, the checker
(tools/usdcheck.py) catching what it should, and Blender's import
(tools/blender/usd_still.py, only where TREESWAY_BLENDER_PYTHON names a Python
with Blender's ``bpy`` module; skipped otherwise)."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

from tests.export.test_export_formats import FPS, _compliant, _pose_error, load_usdcheck, shader_definitions
from treesway.export.gltf import GltfOptions
from treesway.export.motion import bake
from treesway.export.write import export
from treesway.scene import Scene

pytest.importorskip("pxr")
ROOT = Path(__file__).resolve().parents[2]
__all__ = ["shader_definitions"]  # a fixture, used by name


@pytest.fixture(scope="module")
def mixed():
    """Three trees, two of them copies of one individual: ``a, b, a``."""
    from treesway.model import forest
    from treesway.trees.presets import make_tree

    a, b = make_tree("small"), make_tree("small", seed=1)
    trees = forest([a, b, a], np.array([[0, 0, 0], [3, 0, 0], [0, 0, 3]], float), yaw=np.array([0.0, 1.0, 2.0]),
                   name="mixed")
    return bake(Scene(trees), 0.4, FPS, warmup_s=0.2)


@pytest.fixture(scope="module")
def mixed_usda(mixed, tmp_path_factory):
    p = tmp_path_factory.mktemp("mixed") / "mixed.usda"
    res = export(mixed, p, GltfOptions())
    assert res.stats.n_trees == 3 and res.stats.n_individuals == 2 and res.stats.n_instanced == 2
    return p


def test_usd_model_kinds_components_and_instances(mixed, mixed_usda, shader_definitions):
    """The default prim an assembly, the individuals' class a group, each
    individual and each tree a component (a valid model hierarchy); copies
    instance one prototype, a tree of its own is a plain reference; every
    tree keeps its own animation and poses as the simulation."""
    from pxr import Kind, Usd, UsdSkel

    _compliant(mixed_usda)
    stage = Usd.Stage.Open(str(mixed_usda))
    root = stage.GetDefaultPrim()
    assert root.GetPath() == "/mixed" and Usd.ModelAPI(root).GetKind() == Kind.Tokens.assembly
    assert root.IsModel() and root.IsGroup() and Usd.ModelAPI(root).GetAssetName() == "mixed"
    individuals = stage.GetPrimAtPath("/mixed/Individuals")
    assert individuals.IsAbstract() and Usd.ModelAPI(individuals).GetKind() == Kind.Tokens.group
    assert individuals.IsModel()
    protos = list(individuals.GetAllChildren())
    assert [p.GetName() for p in protos] == ["Individual_0", "Individual_1"]
    for g, p in enumerate(protos):
        assert p.IsComponent() and p.IsModel() and Usd.ModelAPI(p).GetAssetName() == f"mixed_Individual_{g}"
    # the models a pipeline walks (class prims are not drawn, so not among them)
    models = sorted(str(p.GetPath()) for p in Usd.PrimRange(root, Usd.PrimDefaultPredicate & Usd.PrimIsModel))
    assert models == ["/mixed", "/mixed/Tree_0", "/mixed/Tree_1", "/mixed/Tree_2"], models
    trees = [stage.GetPrimAtPath(f"/mixed/Tree_{k}") for k in range(3)]
    assert all(t.IsComponent() and t.IsA(UsdSkel.Root) for t in trees)
    assert [t.IsInstance() for t in trees] == [True, False, True]
    assert trees[0].GetPrototype() == trees[2].GetPrototype() and len(stage.GetPrototypes()) == 1
    assert not stage.GetPrimAtPath("/mixed/Animations").IsModel()
    anims = {str(UsdSkel.BindingAPI(t).GetAnimationSourceRel().GetTargets()[0]) for t in trees}
    assert anims == {f"/mixed/Animations/Tree_{k}" for k in range(3)}
    for k in range(3):
        worst, far, n = _pose_error(stage, mixed, k, frames=(0, 2))
        assert n > 0 and worst < 1e-4 and far < 1e-5, (k, worst, far)


def test_usdcheck_finds_a_broken_hierarchy_and_a_wrong_shader_type(mixed_usda, tmp_path, shader_definitions):
    """The checker is not vacuous: a default prim of the wrong kind (its
    trees then no models) and a shader input of a type the specification does
    not give (caught only because the node definitions are registered)."""
    check = load_usdcheck()
    text = mixed_usda.read_text()
    (tmp_path / "mixed_usda_textures").symlink_to(mixed_usda.parent / "mixed_usda_textures")
    kinds = tmp_path / "kinds.usda"
    assert text.count('kind = "assembly"') == 1
    kinds.write_text(text.replace('kind = "assembly"', 'kind = "component"'))
    found = check.model_problems(str(kinds))
    assert any("not 'assembly'" in f for f in found), found
    assert any(f.startswith("/mixed/Tree_1: kind 'component', but not a model") for f in found), found
    typed = tmp_path / "typed.usda"
    assert "float inputs:roughness = 0.9" in text
    typed.write_text(text.replace("float inputs:roughness = 0.9", "double inputs:roughness = 0.9", 1))
    found = check.problems(str(typed))
    assert found and all("roughness" in f for f in found), found
    assert check.problems(str(mixed_usda)) == []


# ---------------------------------------------------------------------------
# Blender (bpy): only where TREESWAY_BLENDER_PYTHON names a Python with bpy
# ---------------------------------------------------------------------------

def _blender(tmp_path, usd: Path, size: int = 240) -> tuple[dict, np.ndarray, np.ndarray]:
    python = os.environ.get("TREESWAY_BLENDER_PYTHON")
    if not python:
        pytest.skip("TREESWAY_BLENDER_PYTHON (a Python with Blender's bpy module) is not set")
    from PIL import Image

    out = tmp_path / f"blender_{usd.stem}"
    proc = subprocess.run([python, str(ROOT / "tools" / "blender" / "usd_still.py"), str(usd), str(out), str(size)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    report = json.loads((out / "report.json").read_text())
    alpha = [np.asarray(Image.open(out / f"{n}.png").convert("RGBA"))[..., 3] for n in ("cutout", "opaque")]
    return report, alpha[0], alpha[1]


def test_blender_imports_the_usdz_with_textured_cutout_leaves(motion_usdz, tmp_path):
    """Blender's USD import of the .usdz: the textures found inside the
    package, the leaf material's alpha driven by the leaf texture's alpha,
    the skeleton animated; rendered, the leaves cover clearly less than the
    same leaves with their alpha disconnected (opaque squares)."""
    report, cutout, opaque = _blender(tmp_path, motion_usdz)
    assert report["import"] == ["FINISHED"]
    assert report["images"]["leaf.png"] == [128, 128] and report["images"]["bark_color.png"] == [256, 256]
    assert report["materials"]["leaf"]["alpha_from_texture"] and not report["materials"]["bark"]["alpha_from_texture"]
    (arm,) = report["armatures"].values()
    assert arm["action"] == "Tree_0" and arm["tip_moved_m"] > 1e-3, arm
    covered, squares = int((cutout > 127).sum()), int((opaque > 127).sum())
    assert 0.3 * squares < covered < 0.85 * squares, (covered, squares)


def test_blender_animates_the_tree_of_its_own_in_a_forest(mixed_usda, tmp_path):
    """In the forest (a .usda, its textures beside it), the tree without
    copies (a plain reference) comes in with its own animation."""
    report, cutout, _ = _blender(tmp_path, mixed_usda, 120)
    assert report["import"] == ["FINISHED"] and (cutout > 127).any()
    assert report["images"]["leaf.png"] == [128, 128]  # found in the folder beside the layer
    moving = {a["action"]: a["tip_moved_m"] for a in report["armatures"].values() if a["action"]}
    assert moving.get("Tree_1", 0.0) > 1e-3, report["armatures"]


@pytest.fixture(scope="module")
def motion_usdz(tmp_path_factory):
    mo = bake(Scene.from_preset(preset="small", seed=2), 0.4, FPS, warmup_s=0.5)
    p = tmp_path_factory.mktemp("usdz") / "small.usdz"
    export(mo, p, GltfOptions())
    return p


def test_a_large_usda_gets_a_note_of_usdc(tmp_path, capsys, monkeypatch):
    """A 1 s .usda of 8 trees was 526 MB of text without a word; the binary
    .usdc of the same stage is about a quarter of that."""
    pytest.importorskip("pxr")
    import treesway.cli.export as cli_export
    from treesway.cli import main

    monkeypatch.setattr(cli_export, "USDA_NOTE_BYTES", 1000)
    assert main(["export", "--preset", "small", "--seconds", "0.2", "-o", str(tmp_path / "t.usda")]) == 0
    assert "note: a .usda is text" in capsys.readouterr().err
    assert main(["export", "--preset", "small", "--seconds", "0.2", "-o", str(tmp_path / "t.usdc")]) == 0
    assert "note: a .usda" not in capsys.readouterr().err


def test_merged_branches_play_at_their_mean_pose_as_in_the_gltf(tmp_path):
    """USD bound a merged branch at its rest pose relative to its joint (the
    glTF at its mean pose over the clip): its tip error at a joint budget was
    2.5-6x the glTF's. Now the same skeletons: the reported error is the
    glTF's, and the bark's vertices, skinned by UsdSkel itself, are within it
    of the simulation (each vertex rigid on its own branch)."""
    pytest.importorskip("pxr")
    from pxr import Usd, UsdGeom, UsdSkel

    from treesway import geometry

    mo = bake(Scene.from_preset("small"), 0.5, FPS, warmup_s=1.0)
    opt = GltfOptions(max_joints=8)
    usd = export(mo, tmp_path / "t.usda", opt)
    glb = export(mo, tmp_path / "t.glb", GltfOptions(max_joints=8, quantize=False))
    assert usd.stats.tip_error_rms_cm == pytest.approx(glb.stats.joint_budget_error_rms_cm, rel=1e-6)
    assert usd.stats.tip_error_max_cm == pytest.approx(glb.stats.joint_budget_error_max_cm, rel=1e-6)
    m = mo.model
    stage = Usd.Stage.Open(str(tmp_path / "t.usda"))
    cache = UsdSkel.Cache()
    root = UsdSkel.Root(stage.GetPrimAtPath(f"/{m.name}/Tree_0"))
    cache.Populate(root, Usd.TraverseInstanceProxies())
    bark = geometry.bark_mesh(m, opt.tube_sides)
    rot, pos, _ = mo.world()
    worst = 0.0
    for f in (0, mo.n_frames - 1):
        for b in cache.ComputeSkelBindings(root, Usd.TraverseInstanceProxies()):
            xf = cache.GetSkelQuery(b.GetSkeleton()).ComputeSkinningTransforms(Usd.TimeCode(f))
            for sq in b.GetSkinningTargets():
                if sq.GetPrim().GetName() == "Bark":
                    pts = UsdGeom.Mesh(sq.GetPrim()).GetPointsAttr().Get(Usd.TimeCode(f))
                    assert sq.ComputeSkinnedPoints(xf, pts, Usd.TimeCode(f))
                    truth = pos[f, bark.bone] + np.einsum("vij,vj->vi", rot[f, bark.bone], bark.local)
                    worst = max(worst, float(np.linalg.norm(np.array(pts) - truth, axis=1).max()))
    assert worst > 0.0  # (branches were merged: the budget costs something)
    assert worst <= 1.25 * usd.stats.tip_error_max_cm / 100 + 1e-4, (worst, usd.stats.tip_error_max_cm)
