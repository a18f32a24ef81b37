"""The base class of the project's Python systems: a LeafSystem with no witness functions.

After every unrestricted update the Simulator asks every system of the diagram for its
witness functions (the update may have changed which are active), and a discrete
MultibodyPlant steps by an unrestricted update. For a system written in Python, pydrake's
trampoline answers by looking up a Python override named ``DoGetWitnessFunctions``. A plain
``LeafSystem`` subclass has no attribute of that name, so the lookup raises and clears an
``AttributeError`` (its message formatted each time) at every plant step, and pybind11 caches
a lookup's answer only when it finds a C++ method. :class:`NoWitnessLeafSystem` puts a C++
method under that name: pybind11 then records "not overridden in Python" at the first query and
runs the C++ default (no witness functions) from then on. The method is never called. It
saves about 1 us per Python system per plant step (benchmarks/README.md, "simulation.py").
"""

from __future__ import annotations

from pydrake.systems.framework import LeafSystem

__all__ = ["NoWitnessLeafSystem"]


class NoWitnessLeafSystem(LeafSystem):
    """A ``LeafSystem`` whose (absent) witness functions cost nothing per simulator step."""

    # Any C++ method marks the override lookup as answered (module docstring); never called.
    DoGetWitnessFunctions = LeafSystem.DoCalcTimeDerivatives
