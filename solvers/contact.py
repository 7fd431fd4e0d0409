"""Smooth Hunt-Crossley foot-ground contact (OpenSim's SmoothSphereHalfSpaceForce,
Serrancoli et al. 2019), as OpenCap's simulations use it.

A sphere of radius r whose centre is at height z above the floor (z_W = 0)
penetrates by d = r - z at rate d' = -z'; v_t is the horizontal velocity of the
sphere's body at the contact point (a sphere rolling on the floor does not
slip). With k = (stiffness^(2/3)) / 2:
    f_Hertz = 4/3 k sqrt(r k) (d^2 + c_f)^(3/4)
    f_n     = f_Hertz (1 + 3/2 c d') (1/2 + tanh(b_d d)/2) (1/2 + tanh(b_v (d' + 2/(3c)))/2)
    f_t     = -f_n (min(v_t/v_s, 1) (mu_d + 2 (mu_s - mu_d) / (1 + (v_t/v_s)^2)) + mu_v v_t) v_t_hat
applied at the contact point below the centre. Written with numpy ufuncs,
so the same code runs on floats and on Drake AutoDiffXd arrays.
"""

from __future__ import annotations

import numpy as np

from drakecap.models.skeleton import ContactModel

# OpenSim's smoothing constants: contact force offset, Hertz and Hunt-Crossley smoothing.
_CONSTANT_FORCE = 1e-5
_HERTZ_SMOOTHING = 300.0
_HUNT_CROSSLEY_SMOOTHING = 50.0
_SLIP_EPSILON = 1e-16


def sphere_force(p_WS: np.ndarray, v_WC: np.ndarray, radius: float,
                 parameters: ContactModel) -> tuple[np.ndarray, np.ndarray]:
    """Force on the sphere from the floor, and where it acts.

    p_WS: (3,) the centre's position in W; v_WC: (3,) the velocity in W of the sphere's body
    at the contact point (below the centre, midway into the floor), which slides on the floor
    as OpenSim's force has it (floats or AutoDiffXd). Its vertical part is the centre's.
    Returns f_W (3,) N and the contact point p_WC (3,).
    """
    depth = radius - p_WS[2]
    depth_rate = -v_WC[2]
    k = 0.5 * parameters.stiffness ** (2.0 / 3.0)
    hertz = (4.0 / 3.0) * k * np.sqrt(radius * k) * (depth * depth + _CONSTANT_FORCE) ** 0.75
    c = parameters.dissipation
    # Far from contact tanh's derivative (through AutoDiff) overflows on its way to 0: quietly.
    with np.errstate(over="ignore"):
        normal = (hertz * (1.0 + 1.5 * c * depth_rate)
                  * (0.5 + 0.5 * np.tanh(_HERTZ_SMOOTHING * depth))
                  * (0.5 + 0.5 * np.tanh(_HUNT_CROSSLEY_SMOOTHING * (depth_rate + 2.0 / (3.0 * c)))))
    slip = np.sqrt(v_WC[0] * v_WC[0] + v_WC[1] * v_WC[1] + _SLIP_EPSILON)
    ratio = slip / parameters.transition_velocity
    # min(ratio, 1), branching on the value so AutoDiff keeps the active branch.
    saturated = ratio if value_of(ratio) < 1.0 else ratio * 0.0 + 1.0
    mu = (saturated * (parameters.dynamic_friction + 2.0 * (parameters.static_friction
                                                            - parameters.dynamic_friction)
                       / (1.0 + ratio * ratio))
          + parameters.viscous_friction * slip)
    friction = normal * mu
    f_W = np.array([-friction * v_WC[0] / slip, -friction * v_WC[1] / slip, normal])
    p_WC = np.array([p_WS[0], p_WS[1], p_WS[2] - radius + 0.5 * depth])
    return f_W, p_WC


def value_of(x) -> float:
    """The value of a float or of a Drake AutoDiffXd (branches are taken on values)."""
    return x.value() if hasattr(x, "value") else float(x)
