"""What a run says of its wind: a named wind as given, and what the flags
changed of it."""

from __future__ import annotations

import pytest

from treesway.cli import main


@pytest.mark.parametrize("flags, said", [
    (["--wind", "gale"], "wind gale: 18.95 m/s toward 0 deg, atmospheric"),
    (["--wind", "Fresh-Breeze", "--wind-speed", "3"], "wind fresh breeze, its speed changed (named 9.35 m/s): 3 m/s"),
    (["--wind", "gale", "--turbulence", "5"], "wind gale, its turbulence changed (named 11.7 m/s, now 5 m/s, "
                                              "intensity 0.0713): 18.95 m/s"),
    (["--wind", "gale", "--wind-speed", "10", "--turbulence", "5"],
     "wind gale, its speed changed (named 18.95 m/s) and its turbulence changed (named 11.7 m/s, now 5 m/s"),
    (["--wind-dir=-0.0001"], "toward 0 deg"),
    (["--wind-dir", "720"], "toward 0 deg"),
])
def test_a_named_wind_is_echoed_with_what_the_flags_changed(capsys, flags, said):
    assert main(["simulate", "--preset", "small", "--seconds", "0.2", *flags]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    assert said in first, first
