"""examples/notebook.ipynb runs top to bottom in a fresh kernel (offscreen GL),
and its outputs hold what it promises: a table, a frame, an inline MP4 video,
a plot and a .glb file."""

import base64
import json
from pathlib import Path

import pytest

NOTEBOOK = Path(__file__).resolve().parent.parent / "examples" / "notebook.ipynb"


def test_notebook_is_stored_without_outputs():
    nb = json.loads(NOTEBOOK.read_text())
    code = [c for c in nb["cells"] if c["cell_type"] == "code"]
    assert code, "the notebook has no code cells"
    for c in code:
        assert c["outputs"] == [] and c["execution_count"] is None, "strip the outputs before committing"


def _outputs(nb, tag):
    cells = [c for c in nb.cells if c.cell_type == "code" and tag in c.metadata.get("tags", [])]
    assert len(cells) == 1, f"expected one cell tagged {tag!r}"
    return cells[0].outputs


@pytest.fixture(scope="module")
def executed(tmp_path_factory):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    pytest.importorskip("ipykernel")
    pytest.importorskip("moderngl")
    from treesway.render.context import GLUnavailable, create_headless_context

    try:
        create_headless_context().release()
    except GLUnavailable as e:
        pytest.skip(f"no headless OpenGL: {e}")
    work = tmp_path_factory.mktemp("notebook")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    mp = pytest.MonkeyPatch()
    mp.delenv("MPLBACKEND", raising=False)  # the kernel's inline backend draws the plots
    try:
        client = nbclient.NotebookClient(nb, timeout=180, kernel_name="python3",
                                         resources={"metadata": {"path": str(work)}})
        client.execute()  # raises CellExecutionError if any cell fails
    finally:
        mp.undo()
    return nb, work


def test_notebook_runs_and_shows_a_table_and_a_frame(executed):
    nb, _ = executed
    for c in nb.cells:
        if c.cell_type == "code":
            assert not [o for o in c.outputs if o.output_type == "error"]
    info = [o for o in _outputs(nb, "info") if "text/html" in o.get("data", {})]
    assert info and "<table>" in info[0].data["text/html"] and "n_branches" in info[0].data["text/html"]
    frame = [o for o in _outputs(nb, "frame") if "image/png" in o.get("data", {})]
    assert frame and base64.b64decode(frame[0].data["image/png"])[:8] == b"\x89PNG\r\n\x1a\n"


def test_notebook_has_an_inline_video(executed):
    nb, _ = executed
    html = [o.data["text/html"] for o in _outputs(nb, "compare") if "text/html" in o.get("data", {})]
    assert html and html[0].startswith("<video")
    b64 = html[0].split("data:video/mp4;base64,", 1)[1].split('"', 1)[0]
    mp4 = base64.b64decode(b64)
    assert mp4[4:8] == b"ftyp" and len(mp4) > 10_000


def test_notebook_has_a_plot_and_writes_a_glb(executed):
    nb, work = executed
    pngs = [o for o in _outputs(nb, "spectra") if "image/png" in o.get("data", {})]
    assert pngs, "the spectra cell drew no plot"
    assert base64.b64decode(pngs[0].data["image/png"])[:8] == b"\x89PNG\r\n\x1a\n"
    glb = work / "paper.glb"
    assert glb.is_file() and glb.read_bytes()[:4] == b"glTF"


def test_numpy_booleans_are_taken_as_booleans_and_other_things_are_not():
    """A sweep over a numpy array hands numpy booleans: the on/off settings
    take them (kept as Python's: they go into JSON), as the numbers take
    numpy numbers; a string is refused where ``bool("no")`` read it as
    True."""
    import numpy as np

    import treesway
    from treesway import DynamicsParams, ParameterError
    from treesway.export.options import GltfOptions
    from treesway.trees.presets import tree_params

    d = DynamicsParams(fix_roots=np.True_, lift=np.False_, stiffening=np.True_, collisions=np.False_).validated()
    assert (d.fix_roots, d.lift, d.stiffening, d.collisions) == (True, False, True, False)
    assert all(type(x) is bool for x in (d.fix_roots, d.lift, d.stiffening, d.collisions))
    json.dumps(d.fix_roots)
    with pytest.raises(ParameterError, match="collisions: got 1, expected True or False"):
        DynamicsParams(collisions=1).validated()
    o = GltfOptions(leaves=np.False_)
    assert o.leaves is False
    p = tree_params("paper", {"flat_sprays": np.True_})
    assert p.flat_sprays is True
    with pytest.raises(ParameterError, match="flat_sprays: got 'yes', expected true or false"):
        tree_params("paper", {"flat_sprays": "yes"})
    small = treesway.preset("small")
    assert treesway.info(small, fix_roots=np.False_)["trunk_fixed"] is False
    with pytest.raises(ParameterError, match="fix_roots: got 'no', expected True or False"):
        treesway.info(small, fix_roots="no")


def test_the_info_table_shows_the_modes_as_frequencies_and_what_moves():
    """In a notebook the info table showed the whole-tree modes as a Python
    repr of dicts with escaped quotes; each mode is its frequency and what
    moves."""
    import treesway

    t = treesway.info(treesway.preset("small"))
    html = t._repr_html_()
    assert "&#x27;" not in html and "{" not in html  # (it was [{&#x27;frequency_hz&#x27;: 0.6364...)
    first = t["modes"][0]
    assert f"{first['frequency_hz']:.4g} Hz {first['moves']}" in html


def test_a_name_where_a_model_belongs_gets_a_line_that_says_so():
    """A preset's name given to forest() or generate_tree() failed deep
    inside with "'str' object has no attribute ..."; Scene.copy takes a
    name as Scene does; a motion_lod list of the wrong length says its
    length."""
    import numpy as np

    import treesway
    from treesway import ParameterError, Scene

    with pytest.raises(ParameterError, match=r"forest: tree 0: got str, expected a TreeModel "
                                             r"\(treesway.preset\('sapling'\) grows one\)"):
        treesway.forest(["sapling", "sapling"], np.zeros((2, 3)))
    with pytest.raises(ParameterError, match=r"generate_tree: params: got str, expected a TreeParams"):
        treesway.generate_tree("small")
    s = Scene("small")
    assert s.copy(model="small").model.n_branch == s.model.n_branch
    two = treesway.forest([treesway.preset("small")] * 4, np.array([[3.0 * i, 0, 0] for i in range(4)]))
    with pytest.raises(ParameterError, match="expected True or 4 bools .one per tree., got 2 bools"):
        Scene(two, motion_lod=[True, False])
    with pytest.raises(ParameterError, match="got 4 values of int64"):
        Scene(two, motion_lod=[1, 0, 0, 1])
    assert Scene(two, motion_lod=np.True_).lod is not None and Scene(two, motion_lod=np.False_).lod is None


def test_the_librarys_camera_errors_name_its_argument_not_the_flag():
    """treesway.show(scene, camera="bird") said "--camera: got 'bird'", a
    flag of the command line; the library names its own argument."""
    import treesway
    from treesway import ParameterError

    s = treesway.Scene("small")
    with pytest.raises(ParameterError, match=r"^camera: got 'bird', expected one of front"):
        treesway.show(s, camera="bird", seconds=0.1)
    with pytest.raises(ParameterError, match=r"^camera: got '0,-20,15': the eye would be"):
        treesway.show(s, camera="0,-20,15", seconds=0.1)
