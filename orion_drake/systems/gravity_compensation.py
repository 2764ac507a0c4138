"""GravityCompensation: the joint torques that hold a robot against gravity."""

from __future__ import annotations

from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import BasicVector, LeafSystem


class GravityCompensation(LeafSystem):
    """tau = -tau_g(q) for a robot described by its own ``controller_plant``.

    Input ``estimated_state``: [q, v] of the controller plant (rad, rad/s).
    Output ``generalized_force``: actuation that cancels gravity, N m (or N),
    one per actuated degree of freedom, in actuator order.

    The system owns the controller plant and its context, so it can be added to
    any diagram on its own.
    """

    def __init__(self, controller_plant: MultibodyPlant):
        super().__init__()
        self._plant = controller_plant
        self._context = controller_plant.CreateDefaultContext()
        self._B_T = controller_plant.MakeActuationMatrix().T
        nx = controller_plant.num_multibody_states()
        nu = controller_plant.num_actuators()
        self.DeclareVectorInputPort("estimated_state", nx)
        self.DeclareVectorOutputPort("generalized_force", nu, self._calc)

    def _calc(self, context, output: BasicVector) -> None:
        x = self.get_input_port(0).Eval(context)
        self._plant.SetPositionsAndVelocities(self._context, x)
        tau_g = self._plant.CalcGravityGeneralizedForces(self._context)
        output.SetFromVector(-(self._B_T @ tau_g))
