"""Marker inverse kinematics on a Drake MultibodyPlant.

The problem, per frame k, is Drake's `InverseKinematics` program
    min_q  sum_i w_i |p_WQi(q) - p_WMi[k]|^2  +  sum_c w_c (q_c - q_c*)^2
    s.t.   q_lower <= q <= q_upper  (the plant's joint limits),
with Q_i the model marker on its body, M_i the measured marker (missing ones
left out of that frame), and locked coordinates held at their default.

Two solver paths reach the same optimum (tests check it):
- "gauss-newton" (default): the sum of squares solved as a bounded nonlinear
  least-squares problem (scipy's trust-region-reflective), with residuals
  from `CalcPointsPositions` and exact Jacobians from
  `CalcJacobianTranslationalVelocity`, warm-started from the previous frame.
  Measured on the lab-validation subject (49 markers): a few ms per frame.
- "snopt": the same `InverseKinematics` program with `AddPositionCost` per
  marker, built each frame (Drake's position costs have fixed targets) and
  solved by Drake's SNOPT from the previous frame: about 80 ms per frame.
The least-squares path wins because it exploits the problem's structure
(J^T J is the exact Gauss-Newton Hessian of a small-residual fit), which a
general NLP solver can only approximate from gradients.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.solvers import SnoptSolver
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from drakecap.errors import DrakecapError
from drakecap.models.plant import R_WG_matrix, SkeletonPlant

MIN_SHARED_MARKERS = 6
SOLVERS = ("gauss-newton", "snopt")


@dataclass
class MarkerTargets:
    """What IK tracks. p_WM: (T, M, 3) m in Drake's world, NaN if missing."""

    names: list[str]
    p_WM: np.ndarray
    weights: np.ndarray          # (M,)
    time: np.ndarray             # (T,)


@dataclass
class IKSolution:
    """coordinates: (T, N) in skeleton order (rad or m).
    marker_error: (T, M) m, distance model-to-measured, NaN if missing."""

    time: np.ndarray
    coordinate_names: list[str]
    coordinates: np.ndarray
    marker_names: list[str]
    marker_error: np.ndarray
    iterations: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))


def marker_targets(sp: SkeletonPlant, names: list[str], p_GM: np.ndarray, time: np.ndarray,
                   weights: dict[str, float] | None = None) -> MarkerTargets:
    """Picks the model markers with weight > 0 that the data has.

    p_GM: (T, M, 3) m in OpenSim's ground (Y up); `weights` overrides the
    model's marker weights by name.
    """
    model = {m.name: m for m in sp.skeleton.markers}
    chosen = []
    for j, name in enumerate(names):
        if name not in model:
            continue
        w = model[name].weight if weights is None else weights.get(name, 0.0)
        if w > 0 and not np.all(np.isnan(p_GM[:, j])):
            chosen.append((j, name, w))
    if len(chosen) < MIN_SHARED_MARKERS:
        shared = sorted(set(names) & set(model))
        raise DrakecapError(
            f"the marker data shares {len(chosen)} weighted markers with the model "
            f"{sp.skeleton.name!r} (at least {MIN_SHARED_MARKERS} needed); shared names: "
            f"{', '.join(shared) or 'none'}")
    columns = [j for j, _, _ in chosen]
    p_WM = p_GM[:, columns] @ R_WG_matrix.T
    return MarkerTargets([n for _, n, _ in chosen], p_WM, np.array([w for _, _, w in chosen]),
                         np.asarray(time, dtype=float))


class MarkerIK:
    """Frame-by-frame marker IK for one plant and one marker set.

    coordinate_targets: name -> (value, weight), soft pulls toward a value
    (the static pose's knee straight, ankle neutral ...).
    """

    def __init__(self, sp: SkeletonPlant, marker_names: list[str], weights: np.ndarray,
                 coordinate_targets: dict[str, tuple[float, float]] | None = None,
                 solver: str = "gauss-newton"):
        if solver not in SOLVERS:
            raise DrakecapError(f"unknown IK solver {solver!r} (choose from {', '.join(SOLVERS)})")
        self.sp, self.plant, self.solver = sp, sp.plant, solver
        self.context = self.plant.CreateDefaultContext()
        skeleton = sp.skeleton
        markers = [skeleton.marker(n) for n in marker_names]
        self.marker_names = list(marker_names)
        self.weights = np.asarray(weights, dtype=float)
        self.sqrt_w = np.sqrt(self.weights)
        self.frames = [sp.body_frame(m.body) for m in markers]
        self.p_BQ = np.array([m.p_BM for m in markers])            # (M, 3)
        # Markers grouped by body: one kinematics call per body, not per marker.
        self.groups = {}
        for i, m in enumerate(markers):
            self.groups.setdefault(m.body, []).append(i)
        self.groups = {body: (sp.body_frame(body), np.array(idx), self.p_BQ[idx].T)
                       for body, idx in self.groups.items()}
        nq = self.plant.num_positions()
        q_default = sp.q_from_coordinates(sp.default_coordinates())
        self.lower = self.plant.GetPositionLowerLimits().copy()
        self.upper = self.plant.GetPositionUpperLimits().copy()
        locked = [sp.q_index[i] for i, c in enumerate(skeleton.coordinates) if c.locked_for_ik]
        self.free = np.setdiff1d(np.arange(nq), locked)
        self.q_default = q_default
        targets = coordinate_targets or {}
        self.target_index = np.array([sp.q_index[sp.coordinate_names.index(n)] for n in targets],
                                     dtype=int)
        self.target_value = np.array([v for v, _ in targets.values()])
        self.target_sqrt_w = np.sqrt(np.array([w for _, w in targets.values()]))
        self.W = self.plant.world_frame()

    # --- residuals -------------------------------------------------------------

    def _model_markers(self, q: np.ndarray, with_jacobian: bool):
        """-> p_WQ (M, 3) and, if asked, Jq_v_WQ (M, 3, nq)."""
        self.plant.SetPositions(self.context, q)
        p_WQ = np.empty((len(self.p_BQ), 3))
        J = np.empty((len(self.p_BQ), 3, len(q))) if with_jacobian else None
        for frame, idx, p_BQ in self.groups.values():
            p_WQ[idx] = self.plant.CalcPointsPositions(self.context, frame, p_BQ, self.W).T
            if with_jacobian:
                Jb = self.plant.CalcJacobianTranslationalVelocity(
                    self.context, JacobianWrtVariable.kQDot, frame, p_BQ, self.W, self.W)
                J[idx] = Jb.reshape(len(idx), 3, -1)
        return p_WQ, J

    def _full_q(self, x: np.ndarray) -> np.ndarray:
        q = self.q_default.copy()
        q[self.free] = x
        return q

    def _residual(self, x, p_WM, valid):
        p_WQ, _ = self._model_markers(self._full_q(x), False)
        r_markers = (self.sqrt_w[valid, None] * (p_WQ[valid] - p_WM[valid])).ravel()
        q = self._full_q(x)
        r_targets = self.target_sqrt_w * (q[self.target_index] - self.target_value)
        return np.concatenate([r_markers, r_targets])

    def _jacobian(self, x, p_WM, valid):
        q = self._full_q(x)
        _, J = self._model_markers(q, True)
        J_markers = (self.sqrt_w[valid, None, None] * J[valid]).reshape(-1, len(q))
        J_targets = np.zeros((len(self.target_index), len(q)))
        J_targets[np.arange(len(self.target_index)), self.target_index] = self.target_sqrt_w
        return np.vstack([J_markers, J_targets])[:, self.free]

    # --- solving ---------------------------------------------------------------

    def initial_guess(self, p_WM: np.ndarray) -> np.ndarray:
        """A starting pose for a frame with no predecessor: the default pose
        moved rigidly (Kabsch) onto the measured markers, as pelvis motion."""
        q = self.q_default.copy()
        valid = ~np.isnan(p_WM).any(axis=1)
        p_WQ, _ = self._model_markers(q, False)
        R, t = _kabsch(p_WQ[valid], p_WM[valid], self.weights[valid])
        pelvis = self.plant.GetBodyByName(self._root_body())
        X_WP = self.plant.EvalBodyPoseInWorld(self.context, pelvis)
        R_WP = R @ X_WP.rotation().matrix()
        p_WP = R @ X_WP.translation() + t
        R_GP = R_WG_matrix.T @ R_WP
        p_GP = R_WG_matrix.T @ p_WP
        return self._set_root(q, R_GP, p_GP)

    def _root_body(self) -> str:
        ground_joints = [j for j in self.sp.skeleton.joints if j.parent == "ground"]
        return ground_joints[0].child

    def _set_root(self, q, R_GP, p_GP):
        """Writes a root pose into the root joint's coordinates, which must be
        three translations then three rotations (OpenSim's free joint)."""
        joint = next(j for j in self.sp.skeleton.joints if j.parent == "ground")
        kinds = [m.kind for m in joint.motions]
        if kinds != ["prismatic"] * 3 + ["revolute"] * 3:
            return q
        sequence = "".join("XYZ"[int(np.argmax(np.abs(m.axis)))] for m in joint.motions[3:])
        signs = [np.sign(m.axis[int(np.argmax(np.abs(m.axis)))]) for m in joint.motions]
        angles = Rotation.from_matrix(R_GP).as_euler(sequence)
        for motion, sign, value in zip(joint.motions, signs,
                                       [*(p_GP[int(np.argmax(np.abs(m.axis)))]
                                          for m in joint.motions[:3]), *angles]):
            i = self.plant.GetJointByName(motion.coordinate).position_start()
            q[i] = sign * value
        return q

    def solve_frame(self, p_WM: np.ndarray, q_guess: np.ndarray) -> tuple[np.ndarray, int]:
        """One frame: p_WM (M, 3) with NaN rows for missing markers."""
        valid = ~np.isnan(p_WM).any(axis=1)
        if valid.sum() < 3:
            return q_guess.copy(), 0
        if self.solver == "snopt":
            return self._solve_snopt(p_WM, valid, q_guess)
        lower, upper = self.lower[self.free], self.upper[self.free]
        x0 = np.clip(q_guess[self.free], lower + 1e-9, upper - 1e-9)
        result = least_squares(self._residual, x0, jac=self._jacobian, bounds=(lower, upper),
                               args=(p_WM, valid), method="trf", x_scale=1.0,
                               ftol=1e-10, xtol=1e-10, gtol=1e-10, max_nfev=100)
        return self._full_q(result.x), int(result.nfev)

    def _solve_snopt(self, p_WM, valid, q_guess):
        ik = InverseKinematics(self.plant, with_joint_limits=True)
        q_var = ik.q()
        for i in np.flatnonzero(valid):
            ik.AddPositionCost(frameA=self.W, p_AP=p_WM[i], frameB=self.frames[i],
                               p_BQ=self.p_BQ[i], C=self.weights[i] * np.eye(3))
        prog = ik.get_mutable_prog()
        locked = np.setdiff1d(np.arange(len(q_guess)), self.free)
        if len(locked):
            prog.AddBoundingBoxConstraint(self.q_default[locked], self.q_default[locked],
                                          q_var[locked])
        for i, value, sqrt_w in zip(self.target_index, self.target_value, self.target_sqrt_w):
            prog.AddQuadraticErrorCost(np.array([[sqrt_w ** 2]]), np.array([value]),
                                       q_var[i:i + 1])
        result = SnoptSolver().Solve(prog, np.clip(q_guess, self.lower, self.upper))
        if not result.is_success():
            raise DrakecapError(f"SNOPT failed on an IK frame: {result.get_solution_result()}")
        return result.GetSolution(q_var), 0

    def marker_errors(self, q: np.ndarray, p_WM: np.ndarray) -> np.ndarray:
        p_WQ, _ = self._model_markers(q, False)
        return np.linalg.norm(p_WQ - p_WM, axis=1)


def solve_trial(sp: SkeletonPlant, targets: MarkerTargets, *, solver: str = "gauss-newton",
                progress=None) -> IKSolution:
    """Frame-by-frame IK over a whole trial, each frame warm-started from the
    last. `progress` is an optional callable(frames_done) for a progress bar."""
    ik = MarkerIK(sp, targets.names, targets.weights, solver=solver)
    T = len(targets.time)
    q = np.empty((T, sp.plant.num_positions()))
    errors = np.full((T, len(targets.names)), np.nan)
    iterations = np.zeros(T, dtype=int)
    q_previous = None
    for k in range(T):
        p_WM = targets.p_WM[k]
        if q_previous is None:
            if (~np.isnan(p_WM).any(axis=1)).sum() < 3:
                q[k] = ik.q_default
                continue
            q_previous = ik.initial_guess(p_WM)
        q[k], iterations[k] = ik.solve_frame(p_WM, q_previous)
        errors[k] = ik.marker_errors(q[k], p_WM)
        q_previous = q[k]
        if progress is not None:
            progress(1)
    return IKSolution(targets.time, list(sp.coordinate_names), sp.coordinates_from_q(q),
                      list(targets.names), errors, iterations)


def _kabsch(P: np.ndarray, Q: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Weighted rigid fit: R, t minimising sum w |R P + t - Q|^2."""
    w = w / w.sum()
    P0, Q0 = w @ P, w @ Q
    H = (P - P0).T @ np.diag(w) @ (Q - Q0)
    U, _, Vt = np.linalg.svd(H)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    R = Vt.T @ D @ U.T
    return R, Q0 - R @ P0
