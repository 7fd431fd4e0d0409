"""Inverse dynamics on the Drake plant with measured external loads.

Per frame, with the skeleton's coordinates x and their derivatives:
    q = q(x),  v = G(x) xdot,  vdot = G(x) xddot + bias(x, xdot)
    tau = M(q) vdot + C(q, v) v - tau_gravity(q) - sum_j J_j^T F_j
and the coordinates' generalized forces are G^T tau (virtual work), so a
coupled motion (the Walker knee's translations) contributes to the knee
angle's moment as OpenSim's CustomJoint does. Drake's
`CalcInverseDynamics` leaves gravity out unless the force elements'
contribution is added to the applied forces first.
"""

from __future__ import annotations

import numpy as np
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.tree import MultibodyForces

from drakecap.io.external_loads import ExternalLoad
from drakecap.models.plant import R_WG_matrix, SkeletonPlant


def generalized_forces(sp: SkeletonPlant, values: np.ndarray, speeds: np.ndarray,
                       accelerations: np.ndarray, loads: list[ExternalLoad],
                       progress=None) -> np.ndarray:
    """(T, N) coordinates, speeds, accelerations (rad, m, /s, /s^2) and loads
    sampled at the same T frames -> (T, N) generalized forces (Nm or N)."""
    plant = sp.plant
    context = plant.CreateDefaultContext()
    W = plant.world_frame()
    bodies = [(plant.GetBodyByName(load.body), load) for load in loads]
    tau = np.empty_like(values)
    for k in range(len(values)):
        G = sp.coupling_jacobian(values[k])
        plant.SetPositions(context, sp.q_from_coordinates(values[k]))
        plant.SetVelocities(context, G @ speeds[k])
        vdot = G @ accelerations[k] + sp.coupling_bias(values[k], speeds[k])
        forces = MultibodyForces(plant)
        plant.CalcForceElementsContribution(context, forces)
        for body, load in bodies:
            force_W = R_WG_matrix @ np.nan_to_num(load.force[k])
            if not force_W.any():
                continue
            # AddInForce wants the point from Bo expressed in the force's frame (W).
            p_BoP_W = R_WG_matrix @ np.nan_to_num(load.p_GP[k]) - body.EvalPoseInWorld(context).translation()
            torque_W = R_WG_matrix @ np.nan_to_num(load.torque[k])
            body.AddInForce(context, p_BoP_W, SpatialForce(torque_W, force_W), W, forces)
        tau[k] = G.T @ plant.CalcInverseDynamics(context, vdot, forces)
        if progress is not None:
            progress(1)
    return tau
