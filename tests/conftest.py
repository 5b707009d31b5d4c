import signal

import numpy as np
import pytest

# A suite started as a background job of a shell without job control inherits
# SIGINT ignored (POSIX shells do that to background commands), and the
# program keeps an ignored SIGINT ignored (as nohup asks): the tests that send
# SIGINT to a command would then test the launcher. Python's own handler back.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

from treesway import build_model
from treesway.model import Materials


@pytest.fixture(scope="module")
def ctx():
    """A headless OpenGL context (render tests); skips where none can be made."""
    pytest.importorskip("moderngl")
    from treesway.render.context import GLUnavailable, create_headless_context

    try:
        c = create_headless_context()
    except GLUnavailable as e:
        pytest.skip(f"no headless OpenGL: {e}")
    yield c
    c.release()


@pytest.fixture(scope="session", autouse=True)
def _generator_compiled():
    """Grow one tree before any test of a process: in a fresh clone the first
    tree grown says on stderr that the generator's kernels compile, once a
    process, which a test that counts a command's stderr lines would
    otherwise read as its own (the line itself is tested in
    tests/trees/test_species.py)."""
    from treesway import preset

    preset("small")


@pytest.fixture(scope="session")
def small():
    from treesway import preset

    return preset("small")


@pytest.fixture(scope="session")
def paper():
    from treesway import preset

    return preset("paper")


def one_branch(length=0.5, radius=0.005, damping_ratio=0.04, with_plane=False, normal=(0.0, 1.0, 0.0),
               area=0.1, vertical=True):
    """A single cantilever standing on the ground (its root may be fixed or free)."""
    axis = np.array([[0.0, 1.0, 0.0]]) if vertical else np.array([[1.0, 0.0, 0.0]])
    kw = {}
    if with_plane:
        kw = dict(plane_branch=np.array([0]), plane_area=np.array([area]), plane_normal=np.array([normal]))
    return build_model(np.array([-1]), np.zeros((1, 3)), axis, np.array([length]), np.array([radius]),
                       materials=Materials(damping_ratio=damping_ratio), **kw)
