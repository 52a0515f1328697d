"""The collision reflex in the real-time runtime: contact_collision's controller at 1 kHz over
the UDP link (127.0.0.1) against the robot server simulating the MuJoCo plant with its
unexpected wall, in its own process (bounded: 0.6 s of control, every wait with a timeout).
"""

from __future__ import annotations

import pytest

pytest.importorskip("mujoco")

#: wall-clock timing over a real link: run alone on the machine (tools/run_tests)
pytestmark = pytest.mark.realtime


def test_the_reflex_reacts_within_10_ms_of_the_contact_over_the_link():
    """The arm meets the wall (the measured states' sphere penetrates it) and the reflex
    reacts on a state at most 10 ms later (the issue's bound; in simulation it is 3 ms), on
    the same states' clock; the run completes without a safe hold, and the server's own
    hold before the controller started kept the arm (its drift under 1 mrad)."""
    from opspace.studies.contact_study import collision_over_link

    r = collision_over_link()
    assert r["ended"] == "completed" and r["safe_hold"] is None, r
    assert r["first_contact"] is not None and r["reacted"] is not None, r
    assert 0.0 <= r["reaction_delay"] <= 0.010, r
    assert r["reaction"] == "compliant"
    assert r["server_hold_drift"] is not None and r["server_hold_drift"] < 1e-3
