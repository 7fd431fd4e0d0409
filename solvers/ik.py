"""Marker inverse kinematics on a Drake MultibodyPlant.

The problem, per frame k, is Drake's `InverseKinematics` program
    min_q  sum_i w_i |p_WQi(q) - p_WMi[k]|^2  +  W sum_c w_c (q_c - q_c*)^2
    s.t.   q_lower <= q <= q_upper  (the plant's joint limits),
with Q_i the model marker on its body, M_i the measured marker (missing ones
left out of that frame), locked coordinates held at their default, and
optional coordinate targets q_c* (the static pose's), W = 2 sum_i w_i as in
OpenSim.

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

    The unknowns are the skeleton's coordinates (N), not the plant's
    positions: coupled positions follow through `q_from_coordinates`, and
    the chain rule through `coupling_jacobian`.
    coordinate_targets: name -> (value, weight), soft pulls toward a value
    (the static pose's knee straight, ankle neutral ...). The weights mean
    what they mean in OpenSim's set-up files: OpenSim (Simbody's Assembler)
    minimises 1/2 sum w_i r_i^2 / sum w_i + sum w_c (q_c - q_c*)^2, so a
    coordinate weight here counts 2 sum w_i times a marker weight.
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
        groups = {}
        for i, m in enumerate(markers):
            groups.setdefault(m.body, []).append(i)
        self.groups = [(sp.body_frame(body), np.array(idx), self.p_BQ[idx].T)
                       for body, idx in groups.items()]
        coordinates = skeleton.coordinates
        self.default = sp.default_coordinates()
        self.lower = np.array([c.range[0] for c in coordinates])
        self.upper = np.array([c.range[1] for c in coordinates])
        self.free = np.array([i for i, c in enumerate(coordinates) if not c.locked_for_ik])
        targets = coordinate_targets or {}
        self.target_index = np.array([sp.coordinate_names.index(n) for n in targets], dtype=int)
        self.target_value = np.array([v for v, _ in targets.values()])
        self.target_sqrt_w = np.sqrt(2.0 * self.weights.sum() * np.array([w for _, w in targets.values()]))
        self.W = self.plant.world_frame()

    # --- residuals -------------------------------------------------------------

    def _model_markers(self, values: np.ndarray, with_jacobian: bool):
        """-> p_WQ (M, 3) and, if asked, J (M, 3, N): d p_WQ / d coordinates."""
        self.plant.SetPositions(self.context, self.sp.q_from_coordinates(values))
        p_WQ = np.empty((len(self.p_BQ), 3))
        J = None
        if with_jacobian:
            J_q = np.empty((len(self.p_BQ), 3, self.plant.num_positions()))
        for frame, idx, p_BQ in self.groups:
            p_WQ[idx] = self.plant.CalcPointsPositions(self.context, frame, p_BQ, self.W).T
            if with_jacobian:
                Jb = self.plant.CalcJacobianTranslationalVelocity(
                    self.context, JacobianWrtVariable.kQDot, frame, p_BQ, self.W, self.W)
                J_q[idx] = Jb.reshape(len(idx), 3, -1)
        if with_jacobian:
            J = J_q @ self.sp.coupling_jacobian(values)
        return p_WQ, J

    def _values(self, x: np.ndarray) -> np.ndarray:
        values = self.default.copy()
        values[self.free] = x
        return values

    def _residual(self, x, p_WM, valid):
        values = self._values(x)
        p_WQ, _ = self._model_markers(values, False)
        r_markers = (self.sqrt_w[valid, None] * (p_WQ[valid] - p_WM[valid])).ravel()
        r_targets = self.target_sqrt_w * (values[self.target_index] - self.target_value)
        return np.concatenate([r_markers, r_targets])

    def _jacobian(self, x, p_WM, valid):
        values = self._values(x)
        _, J = self._model_markers(values, True)
        J_markers = (self.sqrt_w[valid, None, None] * J[valid]).reshape(-1, len(values))
        J_targets = np.zeros((len(self.target_index), len(values)))
        J_targets[np.arange(len(self.target_index)), self.target_index] = self.target_sqrt_w
        return np.vstack([J_markers, J_targets])[:, self.free]

    # --- solving ---------------------------------------------------------------

    def initial_guess(self, p_WM: np.ndarray) -> np.ndarray:
        """Coordinates for a frame with no predecessor: the default pose moved
        rigidly (Kabsch) onto the measured markers, as root motion."""
        values = self.default.copy()
        valid = ~np.isnan(p_WM).any(axis=1)
        p_WQ, _ = self._model_markers(values, False)
        R, t = _kabsch(p_WQ[valid], p_WM[valid], self.weights[valid])
        root = next(j for j in self.sp.skeleton.joints if j.parent == "ground")
        X_WP = self.plant.EvalBodyPoseInWorld(self.context, self.plant.GetBodyByName(root.child))
        R_GP = R_WG_matrix.T @ R @ X_WP.rotation().matrix()
        p_GP = R_WG_matrix.T @ (R @ X_WP.translation() + t)
        return self._set_root(values, root, R_GP, p_GP)

    def _set_root(self, values, root, R_GP, p_GP):
        """Writes a root pose into the root joint's coordinates, when they are
        three translations then three rotations (OpenSim's free joint)."""
        if [m.kind for m in root.motions] != ["prismatic"] * 3 + ["revolute"] * 3:
            return values
        axes = [int(np.argmax(np.abs(m.axis))) for m in root.motions]
        angles = Rotation.from_matrix(R_GP).as_euler("".join("XYZ"[i] for i in axes[3:]))
        amounts = [*(p_GP[i] for i in axes[:3]), *angles]
        for motion, i, amount in zip(root.motions, axes, amounts):
            values[self.sp.coordinate_names.index(motion.coordinate)] = np.sign(motion.axis[i]) * amount
        return values

    def solve_frame(self, p_WM: np.ndarray, guess: np.ndarray) -> tuple[np.ndarray, int]:
        """One frame: p_WM (M, 3) with NaN rows for missing markers; guess and
        result are (N,) coordinates. -> (coordinates, function evaluations)."""
        valid = ~np.isnan(p_WM).any(axis=1)
        if valid.sum() < 3:
            return guess.copy(), 0
        if self.solver == "snopt":
            return self._solve_snopt(p_WM, valid, guess), 0
        lower, upper = self.lower[self.free], self.upper[self.free]
        x0 = np.clip(guess[self.free], lower + 1e-9, upper - 1e-9)
        # Coordinates that no seen marker moves (the arms of a marker set
        # without arm markers) are held: their zero Jacobian columns leave the
        # trust-region steps rank-deficient, and the fit then crawls (a gait
        # frame: 500 evaluations instead of 10).
        moved = np.any(self._jacobian(x0, p_WM, valid) != 0.0, axis=0)

        def full(x_moved):
            x = x0.copy()
            x[moved] = x_moved
            return x

        result = least_squares(lambda x: self._residual(full(x), p_WM, valid), x0[moved],
                               jac=lambda x: self._jacobian(full(x), p_WM, valid)[:, moved],
                               bounds=(lower[moved], upper[moved]), method="trf", x_scale=1.0,
                               ftol=1e-8, xtol=1e-8, gtol=1e-8, max_nfev=100)
        return self._values(full(result.x)), int(result.nfev)

    def _solve_snopt(self, p_WM, valid, guess):
        """Drake's InverseKinematics program on the plant's positions, with the
        coupled positions tied to their coordinates by equality constraints."""
        ik = InverseKinematics(self.plant, with_joint_limits=True)
        q_var = ik.q()
        for i in np.flatnonzero(valid):
            ik.AddPositionCost(frameA=self.W, p_AP=p_WM[i], frameB=self.frames[i],
                               p_BQ=self.p_BQ[i], C=self.weights[i] * np.eye(3))
        prog = ik.get_mutable_prog()
        q_index = self.sp.q_index
        for c in self.sp.couplings:
            driver = q_var[q_index[c.coordinate_index]]
            binding = prog.AddConstraint(_spline_coupling(c.spline), np.zeros(len(c.q_indices)),
                                         np.zeros(len(c.q_indices)), [*q_var[c.q_indices], driver])
            binding.evaluator().set_description(f"coupling[{self.sp.coordinate_names[c.coordinate_index]}]")
        locked = np.setdiff1d(np.arange(len(self.default)), self.free)
        if len(locked):
            prog.AddBoundingBoxConstraint(self.default[locked], self.default[locked],
                                          q_var[q_index[locked]])
        for i, value, sqrt_w in zip(self.target_index, self.target_value, self.target_sqrt_w):
            prog.AddQuadraticErrorCost(np.array([[sqrt_w ** 2]]), np.array([value]),
                                       q_var[q_index[i]:q_index[i] + 1])
        q_guess = self.sp.q_from_coordinates(np.clip(guess, self.lower, self.upper))
        result = SnoptSolver().Solve(prog, q_guess)
        if not result.is_success():
            raise DrakecapError(f"SNOPT failed on an IK frame: {result.get_solution_result()}")
        return self.sp.coordinates_from_q(result.GetSolution(q_var))

    def marker_errors(self, values: np.ndarray, p_WM: np.ndarray) -> np.ndarray:
        p_WQ, _ = self._model_markers(values, False)
        return np.linalg.norm(p_WQ - p_WM, axis=1)


def _spline_coupling(spline):
    """Constraint q_coupled - spline(q_coordinate) = 0 for z = [q_coupled..., q_coordinate],
    in double or AutoDiff (the spline's value plus its slope times the
    coordinate's AutoDiff perturbation)."""
    def evaluate(z):
        coupled, driver = z[:-1], z[-1]
        if z.dtype != object:
            return coupled - spline(driver)
        x = driver.value()
        return coupled - (spline(x) + spline(x, 1) * (driver - x))
    return evaluate


def solve_trial(sp: SkeletonPlant, targets: MarkerTargets, *, solver: str = "gauss-newton",
                progress=None) -> IKSolution:
    """Frame-by-frame IK over a whole trial, each frame warm-started where the last two
    solved frames' motion leads (the last frame's pose alone after a gap). Frames with fewer
    than three markers hold the pose before them. `progress` is an optional
    callable(frames_done) for a progress bar."""
    ik = MarkerIK(sp, targets.names, targets.weights, solver=solver)
    T = len(targets.time)
    coordinates = np.tile(ik.default, (T, 1))
    errors = np.full((T, len(targets.names)), np.nan)
    iterations = np.zeros(T, dtype=int)
    # The last solved frame, and the one before it where the two are neighbours.
    previous, before, solved = None, None, False
    for k in range(T):
        p_WM = targets.p_WM[k]
        last_solved, solved = solved, (~np.isnan(p_WM).any(axis=1)).sum() >= 3
        if solved:
            # From the last frame's pose alone, squats1's deepest frames (74 of 1346) stopped
            # in worse fits (1.3 cm marker RMS there, against 0.97 from the extrapolation), and
            # the trial took 2.5x the evaluations.
            guess = (ik.initial_guess(p_WM) if previous is None else
                     previous if before is None else 2.0 * previous - before)
            coordinates[k], iterations[k] = ik.solve_frame(p_WM, guess)
            before, previous = (previous if last_solved else None), coordinates[k]
        elif previous is not None:
            coordinates[k], before = previous, None
        if previous is not None:
            errors[k] = ik.marker_errors(coordinates[k], p_WM)
        if progress is not None:
            progress(1)
    return IKSolution(targets.time, list(sp.coordinate_names), coordinates,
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
