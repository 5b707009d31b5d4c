"""The documentation site builds with warnings as errors (``mkdocs build
--strict``, as ``make docs`` runs it), has its API pages, and a broken
reference fails the build."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _mkdocs(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    env = dict(os.environ, NO_MKDOCS_2_WARNING="1")
    return subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    pytest.importorskip("mkdocs")
    pytest.importorskip("mkdocstrings_handlers.python")
    out = tmp_path_factory.mktemp("site")
    r = _mkdocs("--site-dir", str(out))
    assert r.returncode == 0, r.stdout + r.stderr
    return out, r.stdout + r.stderr


def test_docs_build_without_warnings(site):
    _, log = site
    assert "WARNING" not in log, log


def test_api_pages_document_the_public_names(site):
    out, _ = site
    pages = {
        "api/scene.html": ["treesway.scene.Scene", "treesway.scene.Scene.from_file", "treesway.scene.Scene.bake",
                           "treesway.scene.clip.Clip"],
        "api/render.html": ["treesway.render.Renderer", "treesway.render.Renderer.frame",
                            "treesway.render.camera.Camera"],
        "api/export.html": ["treesway.export.api.save", "treesway.export.motion.bake",
                            "treesway.export.write.export"],
        "api/scenefile.html": ["treesway.scene.file.load_scene", "treesway.scene.file.build_forest",
                               "treesway.scene.file.SceneSpec"],
        "api/notebook.html": ["treesway.notebook.show", "treesway.notebook.compare", "treesway.notebook.info"],
    }
    for page, ids in pages.items():
        text = (out / page).read_text()
        for ident in ids:
            assert f'id="{ident}"' in text, (page, ident)
        # the docstrings' Sphinx roles became links or code, not raw text
        assert ":class:`" not in text and ":func:`" not in text and ":meth:`" not in text, page
        assert "<p>::</p>" not in text and "::</p>" not in text, page  # reST literal markers are gone
    # a role in a docstring became a working link to another page
    assert 'href="render.html#treesway.render.Renderer"' in (out / "api/scene.html").read_text()


def test_guides_are_in_the_site_and_their_links_work(site):
    out, _ = site
    for name in ("index", "python", "physics", "tree-format", "scene-format", "rendering", "analysis", "export"):
        assert (out / f"{name}.html").is_file(), name
    # a guide's link to a repository file outside docs/ points at a copy in the site
    tree = (out / "tree-format.html").read_text()
    assert 'href="repo/examples/y-tree.json"' in tree
    assert (out / "repo" / "examples" / "y-tree.json").read_bytes() == (ROOT / "examples" / "y-tree.json").read_bytes()


def test_a_broken_reference_fails_the_build(tmp_path):
    pytest.importorskip("mkdocstrings_handlers.python")
    docs = tmp_path / "docs"
    docs.mkdir()
    (docs / "index.md").write_text("# x\n\nSee [the scene][treesway.scene.NoSuchThing].\n\n"
                                   "::: treesway.scene.Scene\n    options:\n      members: false\n")
    (tmp_path / "mkdocs.yml").write_text(
        f"site_name: t\ndocs_dir: docs\nplugins:\n  - mkdocstrings:\n      handlers:\n        python:\n"
        f"          paths: [{ROOT / 'src'}]\n")
    r = _mkdocs("--site-dir", str(tmp_path / "site"), cwd=tmp_path)
    assert r.returncode != 0
    assert "treesway.scene.NoSuchThing" in r.stdout + r.stderr
