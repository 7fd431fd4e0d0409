"""Hill-type muscle mechanics of De Groote et al. (2016), with a rigid or a given tendon stretch.

The curves are those of OpenSim's DeGrooteFregly2016Muscle (its constants, its passive curve
offset so that it is zero at 0.2 optimal fibre lengths). With a rigid tendon the fibre's
length and speed follow from the path's: the fibre keeps its height l_opt sin(alpha_opt) as
it shortens (constant-thickness pennation), so the force along the tendon is affine in the
activation a:

    F = a * F_active + F_passive,   F_active = F_max f_L(l) f_V(v) cos(alpha),
                                    F_passive = F_max (f_PE(l) + beta v) cos(alpha)

with l, v the fibre length and speed normalised by l_opt and by v_max l_opt, beta the fibre
damping. A compliant tendon is the same with the tendon's stretch taken off the path length
(and its rate off the path's speed): `tendon_stretch` gives the stretch that carries a force,
De Groote's tendon curve f_T = c1 exp(k_T (l_T / l_slack - c2)) - c3 inverted. Units: N, m, s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drakecap.models.skeleton import Muscle

# Active force-length: three Gaussian-like terms (b1, b2, b3, b4) each.
_B = np.array([[0.8150671134243542, 1.055033428970575, 0.162384573599574, 0.063303448465465],
               [0.433004984392647, 0.716775413397760, -0.029947116970696, 0.200356847296188],
               [0.1, 1.0, 0.353553390593274, 0.0]])
_KPE = 4.0
_D1, _D2, _D3, _D4 = -0.3211346127989808, -8.149, -0.374, 0.8825327733249912
# The curves' domain (OpenSim's DeGrooteFregly2016Muscle): outside it the fibre is not
# where the muscle model holds.
MIN_FIBER_LENGTH, MAX_FIBER_LENGTH = 0.2, 1.8
ACTIVATION_TIME_S, DEACTIVATION_TIME_S = 0.015, 0.060
# The tendon curve as OpenSim's DeGrooteFregly2016Muscle has it: 4.9 % strain at the maximum
# isometric force, and c2 = 1 and c3 = 0.2 (De Groote's paper: 0.995, 0.250), so that the force is
# zero at the slack length.
_C1, _C2, _C3 = 0.200, 1.0, 0.200
TENDON_STRAIN_AT_ONE = 0.049
_KT = np.log((1.0 + _C3) / _C1) / (1.0 + TENDON_STRAIN_AT_ONE - _C2)


def active_force_length(length: np.ndarray, width: np.ndarray | float = 1.0) -> np.ndarray:
    """f_L of the normalised fibre length; 1 at 1, `width` times as wide about it."""
    length = ((np.asarray(length, dtype=float) - 1.0) / width + 1.0)[..., None]
    b1, b2, b3, b4 = _B.T
    return np.sum(b1 * np.exp(-0.5 * (length - b2) ** 2 / (b3 + b4 * length) ** 2), axis=-1)


def passive_force_length(length: np.ndarray, strain: np.ndarray | float = 0.6) -> np.ndarray:
    """f_PE of the normalised fibre length; 0 at 0.2, 1 at 1 + `strain`."""
    offset = np.exp(_KPE * (MIN_FIBER_LENGTH - 1.0) / strain)
    return (np.exp(_KPE * (np.asarray(length) - 1.0) / strain) - offset) / (np.exp(_KPE) - offset)


def force_velocity(speed: np.ndarray) -> np.ndarray:
    """f_V of the normalised fibre speed (positive lengthening); 1 at 0, 0 at -1."""
    x = _D2 * np.asarray(speed) + _D3
    return _D1 * np.log(x + np.sqrt(x * x + 1.0)) + _D4


def tendon_force_length(length: np.ndarray) -> np.ndarray:
    """f_T of the tendon length normalised by its slack length; 1 at 1 + TENDON_STRAIN_AT_ONE."""
    return _C1 * np.exp(_KT * (np.asarray(length) - _C2)) - _C3


def tendon_stretch(muscles: list[Muscle], forces: np.ndarray) -> np.ndarray:
    """(T, M) m: how far each tendon is stretched past its slack length when it carries
    `forces` (T, M) N (negative forces read as none)."""
    slack = np.array([m.tendon_slack_length for m in muscles])
    f_max = np.array([m.max_isometric_force for m in muscles])
    normalised = np.maximum(forces, 0.0) / f_max
    return slack * (_C2 + np.log((normalised + _C3) / _C1) / _KT - 1.0)


@dataclass
class FiberState:
    """Per frame and muscle (T, M): normalised fibre length and speed, cos(pennation), and
    the active (at full activation) and passive forces along the tendon (N)."""

    length: np.ndarray
    speed: np.ndarray
    cos_pennation: np.ndarray
    active: np.ndarray
    passive: np.ndarray


def fiber_state(muscles: list[Muscle], lengths: np.ndarray, speeds: np.ndarray,
                stretch: np.ndarray | float = 0.0, stretch_rate: np.ndarray | float = 0.0) -> FiberState:
    """Fibre state from path lengths (T, M) m and lengthening speeds (T, M) m/s, the tendons
    stretched by `stretch` (T, M) m at `stretch_rate` m/s past their slack length (0: rigid)."""
    lengths, speeds = lengths - stretch, speeds - stretch_rate
    l_opt = np.array([m.optimal_fiber_length for m in muscles])
    l_slack = np.array([m.tendon_slack_length for m in muscles])
    height = l_opt * np.sin([m.pennation_at_optimal for m in muscles])
    f_max = np.array([m.max_isometric_force for m in muscles])
    v_max = np.array([m.max_contraction_velocity for m in muscles]) * l_opt
    along = lengths - l_slack                          # the fibre's length along the tendon
    fiber = np.sqrt(along ** 2 + height ** 2)
    cos_pennation = np.clip(along / fiber, 0.0, 1.0)
    length = fiber / l_opt
    speed = speeds * cos_pennation / v_max
    velocity_factor = force_velocity(np.clip(speed, -1.0, 1.0))
    width = np.array([m.active_width_scale for m in muscles])
    active = f_max * active_force_length(length, width) * velocity_factor * cos_pennation
    strain = np.array([m.passive_strain for m in muscles])
    damping = np.array([m.fiber_damping for m in muscles])
    passive = f_max * (np.maximum(passive_force_length(length, strain), 0.0) + damping * speed) * cos_pennation
    return FiberState(length, speed, cos_pennation, active, passive)


def activation_rate_bounds(a: np.ndarray, activation_s: float = ACTIVATION_TIME_S,
                           deactivation_s: float = DEACTIVATION_TIME_S):
    """De Groote et al. (2016)'s activation dynamics, da/dt = (u - a) / tau(a, u), with
    tau = tau_a s(a) when u > a, else tau_d / s(a), s(a) = 0.5 + 1.5 a, for excitations u
    in [0, 1]: the fastest rise g(a) = (1 - a) / (tau_a s(a)) (convex in a) and the fastest
    fall f(a) = -a s(a) / tau_d (concave), and their slopes: -> (g, dg/da, f, df/da) (1/s),
    each shaped as `a`."""
    a = np.asarray(a, dtype=float)
    s = 0.5 + 1.5 * a
    rise = (1.0 - a) / (activation_s * s)
    rise_slope = -(s + 1.5 * (1.0 - a)) / (activation_s * s * s)
    fall = -a * s / deactivation_s
    fall_slope = -(0.5 + 3.0 * a) / deactivation_s
    return rise, rise_slope, fall, fall_slope


# The groups the summary reports, by LaiUhlrich2022's muscle names (without the side).
MUSCLE_GROUPS = {
    "vasti": ("vasmed", "vasint", "vaslat"),
    "rectus_femoris": ("recfem",),
    "hamstrings": ("bflh", "bfsh", "semimem", "semiten"),
    "gluteus_maximus": ("glmax1", "glmax2", "glmax3"),
    "soleus": ("soleus",),
    "gastrocnemius": ("gasmed", "gaslat"),
    "tibialis_anterior": ("tibant",),
    "iliopsoas": ("iliacus", "psoas"),
}


def group_forces(muscle_names: list[str], forces: np.ndarray) -> dict[str, np.ndarray]:
    """The main groups' summed forces (T,) N per side, keyed '<group>_<side>' (r, l)."""
    groups = {}
    for group, members in MUSCLE_GROUPS.items():
        for side in ("r", "l"):
            columns = [muscle_names.index(f"{m}_{side}") for m in members if f"{m}_{side}" in muscle_names]
            if columns:
                groups[f"{group}_{side}"] = forces[:, columns].sum(axis=1)
    return groups
