"""Smooth gain and target changes: the numbers of docs/smooth-changes.md.

    .venv/bin/python tools/smooth_report.py            # about 10 s of simulated runs

The runs are :mod:`opspace.studies.smooth_study`'s (what ``tests/test_smooth_changes.py``
asserts on).
"""

from __future__ import annotations

from opspace.studies.smooth_study import (
    K_NEW,
    MODES,
    T_CHANGE,
    reference_check,
    stiffness_change,
    target_jump,
)


def main() -> None:
    print(f"| stiffness change 200 -> {K_NEW:g} N/m at {T_CHANGE:g} s | largest torque step "
          "[N m] | largest energy rise after the change [J] |")
    print("|---|---|---|")
    for mode in MODES:
        r = stiffness_change(mode)
        print(f"| {mode} | {r['torque_step']:.4f} | {r['energy_rise']:.4f} |")
        if mode == "ramp":
            err, moved = reference_check(r)
    print(f"\nramp: tracking error of the ideal with K(t) {1e3 * err:.3f} mm; the change moves "
          f"the ideal by {1e3 * moved:.3f} mm\n")
    print("| 0.3 m target jump | peak EE speed [m/s] | max tracking error of the ideal [mm] |")
    print("|---|---|---|")
    for limited in (False, True):
        r = target_jump(limited)
        print(f"| {'limited (0.25 m/s, 1 m/s^2)' if limited else 'at once'} | "
              f"{r['peak_speed']:.3f} | {1e3 * r['max_tracking_error']:.3f} |")


if __name__ == "__main__":
    main()
