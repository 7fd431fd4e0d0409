"""One knot's dynamics residual, with exact Jacobians from Drake's AutoDiff.

At knot k, with coordinates x, speeds xd, accelerations xdd (N each) and
actuator torques u (Na):
    r(x, xd, xdd, u) = G(x)^T tau(q, v, vdot, F_contact(q, v)) - B u = 0
where q = q(x), v = G xd, vdot = G xdd + bias(x, xd) (the coupled knee
positions follow their splines), tau is Drake's inverse dynamics with
gravity and the contact spheres' forces, and B maps the actuators onto
their coordinates (none on the pelvis: its rows must vanish on their own,
so the motion needs no residual forces).

Derivatives: AutoDiff over (x, xd) only (2N), seeded through the coupling
map; d r / d xdd = G^T M G from the mass matrix and d r / d u = -B.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.multibody.math import SpatialForce, SpatialForce_
from pydrake.multibody.tree import MultibodyForces, MultibodyForces_

from drakecap.models.plant import SkeletonPlant
from drakecap.models.skeleton import ContactModel
from drakecap.solvers.contact import sphere_force, value_of

# A sphere this far clear of the floor (m) is skipped: its smoothed force is under 1e-8 N
# (the Hertz term's tanh switch at 300/m), and a swing foot's spheres are all clear.
CLEAR_OF_FLOOR_M = 0.05


@dataclass
class KnotOutput:
    """residual (N,), jacobian (N, 3N + Na) in [x, xd, xdd, u] order, and the
    spheres' forces f_W (S, 3) N at contact points p_WC (S, 3) m."""

    residual: np.ndarray
    jacobian: np.ndarray
    f_W: np.ndarray
    p_WC: np.ndarray


class KnotDynamics:
    def __init__(self, sp: SkeletonPlant, contact: ContactModel, actuated: np.ndarray):
        self.sp = sp
        self.plant = sp.plant
        self.plant_ad = sp.plant.ToAutoDiffXd()
        self.context = self.plant.CreateDefaultContext()
        self.context_ad = self.plant_ad.CreateDefaultContext()
        self.contact = contact
        self.n = len(sp.coordinate_names)
        self.actuated = np.asarray(actuated)                 # coordinate indices with a torque
        self.B = np.zeros((self.n, len(self.actuated)))
        self.B[self.actuated, np.arange(len(self.actuated))] = 1.0

    def _coupling_derivatives(self, x, xd, xdd):
        """dv/dx, d vdot/dx and d vdot/dxd (nq, N) from the splines' higher derivatives."""
        nq = self.plant.num_positions()
        dv_dx = np.zeros((nq, self.n))
        dvdot_dx = np.zeros((nq, self.n))
        dvdot_dxd = np.zeros((nq, self.n))
        for c in self.sp.couplings:
            i, d = c.q_indices, c.coordinate_index
            second, third = c.spline(x[d], 2), c.spline(x[d], 3)
            dv_dx[i, d] = second * xd[d]
            dvdot_dx[i, d] = second * xdd[d] + third * xd[d] ** 2
            dvdot_dxd[i, d] = 2.0 * second * xd[d]
        return dv_dx, dvdot_dx, dvdot_dxd

    def evaluate(self, x, xd, xdd, u, jacobian: bool = True) -> KnotOutput:
        """The residual and, unless `jacobian` is False (line searches), its
        Jacobian; without it only double arithmetic runs (about 20x faster)."""
        sp = self.sp
        q = sp.q_from_coordinates(x)
        G = sp.coupling_jacobian(x)
        v = G @ xd
        vdot = G @ xdd + sp.coupling_bias(x, xd)
        if not jacobian:
            plant, context = self.plant, self.context
            plant.SetPositionsAndVelocities(context, np.concatenate([q, v]))
            forces = MultibodyForces(plant)
            plant.CalcForceElementsContribution(context, forces)
            f_W, p_WC = self._add_contact(plant, context, forces, SpatialForce)
            tau = plant.CalcInverseDynamics(context, vdot, forces)
            return KnotOutput(G.T @ tau - self.B @ u, None, f_W, p_WC)
        dv_dx, dvdot_dx, dvdot_dxd = self._coupling_derivatives(x, xd, xdd)
        zeros = np.zeros_like(G)
        qv_ad = InitializeAutoDiff(np.concatenate([q, v]),
                                   np.vstack([np.hstack([G, zeros]), np.hstack([dv_dx, G])]))
        vdot_ad = InitializeAutoDiff(vdot, np.hstack([dvdot_dx, dvdot_dxd])).ravel()
        plant, context = self.plant_ad, self.context_ad
        plant.SetPositionsAndVelocities(context, qv_ad.ravel())
        forces = MultibodyForces_[AutoDiffXd](plant)
        plant.CalcForceElementsContribution(context, forces)
        f_W, p_WC = self._add_contact(plant, context, forces, SpatialForce_[AutoDiffXd])
        tau = plant.CalcInverseDynamics(context, vdot_ad, forces)
        tau_value, tau_gradient = ExtractValue(tau).ravel(), ExtractGradient(tau)
        residual = G.T @ tau_value - self.B @ u
        d_residual = G.T @ tau_gradient                          # (N, 2N) over (x, xd)
        for c in self.sp.couplings:                              # d(G^T)/dx tau
            d_residual[c.coordinate_index, c.coordinate_index] += (
                c.spline(x[c.coordinate_index], 2) @ tau_value[c.q_indices])
        self.plant.SetPositions(self.context, q)
        mass = G.T @ self.plant.CalcMassMatrix(self.context) @ G
        jacobian = np.hstack([d_residual, mass, -self.B])
        return KnotOutput(residual, jacobian, ExtractValue(f_W).reshape(-1, 3),
                          ExtractValue(p_WC).reshape(-1, 3))

    def _add_contact(self, plant, context, forces, spatial_force):
        """Adds every sphere's floor force to `forces` (double or AutoDiff plant)."""
        W = plant.world_frame()
        f_all, p_all = [], []
        for sphere in self.contact.spheres:
            body = plant.GetBodyByName(sphere.body)
            X_WB = body.EvalPoseInWorld(context)
            p_BS_W = X_WB.rotation().multiply(np.array(sphere.p_BS, dtype=float))
            p_WS = X_WB.translation() + p_BS_W
            if value_of(p_WS[2]) > sphere.radius + CLEAR_OF_FLOOR_M:
                f_all.append(0.0 * p_WS)                    # zero, of p_WS's scalar type
                p_all.append(p_WS)
                continue
            V_WB = body.EvalSpatialVelocityInWorld(context)
            # The body's point at the contact (below the centre, midway into the floor) slides
            # on the floor, not the centre: a foot rolling on its heel does not slip.
            p_SC = np.array([0.0 * p_WS[2], 0.0 * p_WS[2], -0.5 * (sphere.radius + p_WS[2])])
            v_WC = V_WB.translational() + _cross(V_WB.rotational(), p_BS_W + p_SC)
            f_W, p_WC = sphere_force(p_WS, v_WC, sphere.radius, self.contact)
            no_torque = 0.0 * f_W                      # of f_W's scalar type
            body.AddInForce(context, p_WC - X_WB.translation(), spatial_force(no_torque, f_W),
                            W, forces)
            f_all.append(f_W)
            p_all.append(p_WC)
        return np.array(f_all).reshape(-1, 3), np.array(p_all).reshape(-1, 3)


def _cross(a, b):
    """a x b of two (3,) arrays of floats or AutoDiffXd (numpy's cross costs 30x as much on them)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])

