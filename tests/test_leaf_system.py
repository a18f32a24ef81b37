"""NoWitnessLeafSystem: the base of every Python system of the package."""

from __future__ import annotations

import importlib
import inspect
import pkgutil

import numpy as np
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.multibody.tree import SpatialInertia, UnitInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem

import drake_ibvs.systems
from drake_ibvs.systems.leaf_system import NoWitnessLeafSystem


def test_every_system_of_the_package_is_a_no_witness_leaf_system() -> None:
    systems = []
    for info in pkgutil.iter_modules(drake_ibvs.systems.__path__):
        module = importlib.import_module(f"drake_ibvs.systems.{info.name}")
        for _, cls in inspect.getmembers(module, inspect.isclass):
            if issubclass(cls, LeafSystem) and cls.__module__ == module.__name__:
                systems.append(cls)
    assert len(systems) >= 6
    for cls in systems:
        assert cls is NoWitnessLeafSystem or issubclass(cls, NoWitnessLeafSystem), cls


class _Counter(NoWitnessLeafSystem):
    """Counts its periodic updates."""

    def __init__(self) -> None:
        super().__init__()
        self.count_index = self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(0.01, 0.0, self._update)

    def _update(self, context, discrete_state) -> None:
        discrete_state.set_value(self.count_index, context.get_discrete_state(0).value() + 1.0)


def test_simulates_beside_a_discrete_plant_with_no_witness_functions() -> None:
    # The plant steps by unrestricted updates, after each of which the Simulator queries the
    # witness functions of every system: the stand-in must never be called in their place.
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, 0.001)
    body = plant.AddRigidBody(
        "ball", SpatialInertia(1.0, np.zeros(3), UnitInertia.SolidSphere(0.1))
    )
    plant.Finalize()
    counter = builder.AddSystem(_Counter())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(0.1)
    context = simulator.get_context()
    count = counter.GetMyContextFromRoot(context).get_discrete_state(0).value()[0]
    assert count == 10  # updates at t = 0, 0.01, ..., 0.09 (AdvanceTo stops before 0.1)
    # The plant did step: the free ball fell under gravity.
    z = plant.EvalBodyPoseInWorld(plant.GetMyContextFromRoot(context), body).translation()[2]
    assert z < -0.04
