"""The command's entry points: the ``treesway`` script, ``python -m treesway``
and ``python -m treesway.cli`` are one command."""

import subprocess
import sys

import pytest


@pytest.mark.parametrize("module", ["treesway", "treesway.cli"])
def test_python_m_runs_the_command(module):
    r = subprocess.run([sys.executable, "-m", module, "--version"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("treesway "), r.stdout
    r = subprocess.run([sys.executable, "-m", module, "simulate", "--bogus"], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 2
    assert r.stderr.strip().splitlines()[-1].startswith("treesway simulate: error: unrecognized arguments: --bogus")
