"""Analytic validation cases of the contact model and integrator.

Each case builds a tiny system, runs it, and returns a :class:`Check` per
quantity: expected (analytic) and measured values with a stated tolerance.
``bladeseg validate`` prints them; ``tests/studies/validate_test.py`` asserts
them. The cases live by concept:

* :mod:`~bladeseg.studies.validate_impacts`: head-on collisions, eps = 0.8 and 0.3, phase scans
* :mod:`~bladeseg.studies.validate_surfaces`: sliding, rolling, inclines, the tangential spring
* :mod:`~bladeseg.studies.validate_rotation`: angular momentum, spin transfer through friction
* :mod:`~bladeseg.studies.validate_conservation`: momentum, the energy error's order
* :mod:`~bladeseg.studies.validate_periodic`: the blade across z = L_z, a contact crossing it
* :mod:`~bladeseg.studies.validate_core`: :class:`Check` and the shared helpers
"""
from __future__ import annotations

from bladeseg.studies.validate_conservation import (MIN_ENERGY_ORDER, energy_convergence, gas, momentum,
                                                    total_energy)
from bladeseg.studies.validate_core import Check
from bladeseg.studies.validate_impacts import damped_impacts, impact, measure_impact, measure_impacts, phase_scan
from bladeseg.studies.validate_periodic import blade_kinematics, periodic_history
from bladeseg.studies.validate_rotation import angular_momentum, spin_transfer
from bladeseg.studies.validate_surfaces import incline, on_boulder, slide_to_roll, tangential_oscillation

__all__ = ["CASES", "Check", "run_all", "MIN_ENERGY_ORDER", "angular_momentum", "blade_kinematics",
           "damped_impacts", "energy_convergence", "gas", "impact", "incline", "measure_impact",
           "measure_impacts", "momentum", "on_boulder", "periodic_history", "phase_scan", "slide_to_roll",
           "spin_transfer", "tangential_oscillation", "total_energy"]

CASES = {
    "impact-equal": lambda: impact(1.0),
    "impact-unequal": lambda: impact(2.0),
    "impact-wall": lambda: impact(onto_wall=True),
    "impact-damped": lambda: damped_impacts(),
    "impact-phases": lambda: phase_scan(),
    "slide-to-roll": lambda: slide_to_roll(),
    "incline-roll": lambda: incline(10.0, 0.4),
    "incline-slide": lambda: incline(30.0, 0.1),
    "tangential-spring": lambda: tangential_oscillation(),
    "angular-momentum": lambda: angular_momentum(),
    "spin-transfer": lambda: spin_transfer(),
    "momentum": lambda: momentum(),
    "energy-order": lambda: energy_convergence()[0],
    "blade-kinematics": lambda: blade_kinematics(),
    "periodic-history": lambda: periodic_history(),
}


def run_all(names=None):
    out = []
    for name in names or CASES:
        out.extend(CASES[name]())
    return out
