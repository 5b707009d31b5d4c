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
