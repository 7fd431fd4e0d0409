"""Muscle-tendon lengths and moment arms from a skeleton's muscle paths.

A path is a chain of fixed points on bodies; where a segment would cut through one of the
path's wrap cylinders it is replaced by two tangent segments and a helix on the cylinder.
The wrap is OpenSim's (`WrapCylinder::wrapLine`, SIMM's algorithm), computed the same way,
including its quadrant rule, its tangent points slid along the axis, its cylinder length
check and, for paths with several wrap objects, its iteration and tangency adjustment; so
our lengths are OpenSim's, not those of another geodesic. A moment arm is the generalised
force of a unit tension (the virtual work of the straight segments, the wrap's tangent
points fixed on its cylinder), as OpenSim's MomentArmSolver computes it; for a smooth path
it is -dL/dq.

Frames: W Drake's world, B a body, C a wrap cylinder's frame (axis z_C). Shapes: T frames,
M muscles, N coordinates. Units: m, rad.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable

from drakecap.errors import DrakecapError
from drakecap.models.plant import SkeletonPlant, transform
from drakecap.models.skeleton import Muscle

NO_WRAP, INSIDE_RADIUS, WRAPPED, MANDATORY_WRAP = 0, 1, 2, 3
_EPS = np.finfo(float).eps
_LINE_EPSILON = 1e-5
_ROUNDOFF = 2e-13
_TANGENCY = np.radians(0.1)
_MAX_ADJUSTMENTS = 100
_DN = np.array([0.0, 0.0, 1.0])
_P0 = np.array([0.0, 0.0, -1.0])


@dataclass
class MusclePathState:
    """Path lengths (T, M) m and moment arms (T, M, N) m (or m/m for translations),
    the muscles in `muscles` order and the coordinates in the skeleton's."""

    muscles: list[str]
    lengths: np.ndarray
    moment_arms: np.ndarray

    def lengthening_speeds(self, speeds: np.ndarray) -> np.ndarray:
        """(T, M) m/s from coordinate speeds (T, N): dL/dt = -sum_c r_c qdot_c."""
        return -np.einsum("tmn,tn->tm", self.moment_arms, speeds)


class MusclePaths:
    """The paths of a plant's skeleton's muscles (all, or those named)."""

    def __init__(self, sp: SkeletonPlant, names: list[str] | None = None):
        skeleton = sp.skeleton
        if not skeleton.muscles:
            raise DrakecapError(f"the model {skeleton.name} has no muscles")
        self.sp = sp
        self.muscles: list[Muscle] = [skeleton.muscle(n) for n in names] if names else list(skeleton.muscles)
        self.cylinders = {w.name: w for w in skeleton.wrap_cylinders}
        used = {p.body for m in self.muscles for p in m.points}
        used |= {self.cylinders[w.cylinder].body for m in self.muscles for w in m.wraps}
        self.bodies = sorted(used)
        self._body_index = {name: i for i, name in enumerate(self.bodies)}
        self._X_BC = {name: transform(w.X_BW).GetAsMatrix4() for name, w in self.cylinders.items()}

    def evaluate(self, coordinates: np.ndarray, moment_arms: bool = True,
                 progress=None) -> MusclePathState:
        """Lengths (and moment arms) at coordinates (T, N) in skeleton order."""
        coordinates = np.atleast_2d(np.asarray(coordinates, dtype=float))
        X_WB, J_WB = self._body_kinematics(coordinates, moment_arms, progress)
        T, N = coordinates.shape
        lengths = np.empty((T, len(self.muscles)))
        arms = np.zeros((T, len(self.muscles), N)) if moment_arms else None
        G = np.stack([self.sp.coupling_jacobian(values) for values in coordinates]) if moment_arms else None
        for j, muscle in enumerate(self.muscles):
            lengths[:, j], segments = self._path(muscle, X_WB)
            if moment_arms:
                arms[:, j] = self._moment_arms(segments, X_WB, J_WB, G)
        return MusclePathState([m.name for m in self.muscles], lengths, arms)

    # --- kinematics of the bodies the paths touch --------------------------------

    def _body_kinematics(self, coordinates, jacobians: bool, progress):
        plant = self.sp.plant
        context = plant.CreateDefaultContext()
        W = plant.world_frame()
        frames = [self.sp.body_frame(name) for name in self.bodies]
        T, nb, nv = len(coordinates), len(frames), plant.num_velocities()
        X_WB = np.empty((T, nb, 4, 4))
        J_WB = np.empty((T, nb, 6, nv)) if jacobians else None
        q = self.sp.q_from_coordinates(coordinates)
        for k in range(T):
            plant.SetPositions(context, q[k])
            for i, frame in enumerate(frames):
                X_WB[k, i] = frame.CalcPoseInWorld(context).GetAsMatrix4()
                if jacobians:
                    J_WB[k, i] = plant.CalcJacobianSpatialVelocity(
                        context, JacobianWrtVariable.kV, frame, np.zeros(3), W, W)
            if progress is not None:
                progress(1)
        return X_WB, J_WB

    def _station(self, X_WB, body: str, p_B) -> np.ndarray:
        X = X_WB[:, self._body_index[body]]
        return X[:, :3, :3] @ np.asarray(p_B) + X[:, :3, 3]

    # --- the path ----------------------------------------------------------------

    def lines(self, coordinates: np.ndarray) -> list[np.ndarray]:
        """Each muscle's path as straight segments (T, S, 2, 3) in W (m), a wrap's arc as its
        chord; NaN where a frame's path has fewer segments. For drawing."""
        X_WB, _ = self._body_kinematics(np.atleast_2d(coordinates), False, None)
        lines = []
        for muscle in self.muscles:
            _, segments = self._path(muscle, X_WB)
            lines.append(np.stack([np.stack([p_a, p_b], axis=1) for _, p_a, _, p_b in segments], axis=1))
        return lines

    def _path(self, muscle: Muscle, X_WB):
        """-> lengths (T,), and the path's straight segments [(body_a, p_Wa, body_b, p_Wb)]
        with (T, 3) end points (NaN where a frame's path lacks that segment); a wrap's chord is
        one of them, on the cylinder's body at both ends, so that it adds no moment."""
        points = [(p.body, self._station(X_WB, p.body, p.p_BP)) for p in muscle.points]
        if len(muscle.wraps) <= 1:
            return self._single_wrap_path(muscle, points, X_WB)
        return self._iterated_path(muscle, points, X_WB)

    def _cylinder_frame(self, name, X_WB):
        """X_WC (T, 4, 4) of a wrap cylinder."""
        cylinder = self.cylinders[name]
        return X_WB[:, self._body_index[cylinder.body]] @ self._X_BC[name]

    def _wrap(self, name, X_WC, p_W1, p_W2, adjust: bool):
        """wrap_line on (n,) segments given in W; returns code, r_W1, r_W2, arc length."""
        cylinder = self.cylinders[name]
        R, o = X_WC[:, :3, :3], X_WC[:, :3, 3]
        to_C = lambda p: np.einsum("nji,nj->ni", R, p - o)                      # noqa: E731
        code, r1, r2, arc = wrap_line(to_C(p_W1), to_C(p_W2), cylinder.radius, cylinder.length,
                                      cylinder.quadrant, adjust)
        return code, np.einsum("nij,nj->ni", R, r1) + o, np.einsum("nij,nj->ni", R, r2) + o, arc

    def _single_wrap_path(self, muscle, points, X_WB):
        T = X_WB.shape[0]
        straight = [np.linalg.norm(points[i + 1][1] - points[i][1], axis=1) for i in range(len(points) - 1)]
        lengths = np.sum(straight, axis=0)
        segments = [(a[0], a[1], b[0], b[1]) for a, b in zip(points[:-1], points[1:])]
        if not muscle.wraps:
            return lengths, segments
        wrap = muscle.wraps[0]
        cylinder = self.cylinders[wrap.cylinder]
        X_WC = self._cylinder_frame(wrap.cylinder, X_WB)
        first = wrap.first if wrap.first is not None else 0
        last = wrap.last if wrap.last is not None else len(points) - 1
        best = np.full(T, -1)
        best_change = np.full(T, np.inf)
        mandatory = np.zeros(T, bool)
        results = {}
        for i in range(first, last):
            code, r1, r2, arc = self._wrap(wrap.cylinder, X_WC, points[i][1], points[i + 1][1], adjust=False)
            change = (np.linalg.norm(r1 - points[i][1], axis=1) + arc
                      + np.linalg.norm(points[i + 1][1] - r2, axis=1) - straight[i])
            take_mandatory = (code == MANDATORY_WRAP) & ~mandatory
            take_wrapped = (code == WRAPPED) & ~mandatory & (change < best_change)
            take = take_mandatory | take_wrapped
            best[take], best_change[take] = i, change[take]
            mandatory |= take_mandatory
            results[i] = (r1, r2)
        wrapped = best >= 0
        lengths = np.where(wrapped, lengths + np.where(wrapped, best_change, 0.0), lengths)
        segments = []
        for i, (a, b) in enumerate(zip(points[:-1], points[1:])):
            here = (best == i)[:, None]
            if i not in results or not here.any():
                segments.append((a[0], a[1], b[0], b[1]))
                continue
            r1, r2 = results[i]
            nan = np.full_like(r1, np.nan)
            # Where this segment wraps, it is a->r1 and r2->b, the tangent points on the
            # cylinder's body; elsewhere a->b.
            segments.append((a[0], a[1], b[0], np.where(here, nan, b[1])))
            segments.append((a[0], np.where(here, a[1], nan), cylinder.body, np.where(here, r1, nan)))
            segments.append((cylinder.body, np.where(here, r1, nan), cylinder.body, np.where(here, r2, nan)))
            segments.append((cylinder.body, np.where(here, r2, nan), b[0], np.where(here, b[1], nan)))
        return lengths, segments

    def _iterated_path(self, muscle, points, X_WB):
        """OpenSim's GeometryPath::applyWrapObjects for several wrap objects. Each frame keeps
        its own path (a list of elements); the frames step through the iterations together,
        so that every wrap is computed for all the frames that need it in one call."""
        T = X_WB.shape[0]
        X_WC = {w.cylinder: self._cylinder_frame(w.cylinder, X_WB) for w in muscle.wraps}
        paths = [[("point", i, body, p[k]) for i, (body, p) in enumerate(points)] for k in range(T)]
        orders = [list(range(len(muscle.wraps))) for _ in range(T)]
        last_length = np.full(T, np.inf)
        lengths = np.zeros(T)
        live = list(range(T))
        for iteration in range(8):
            results = np.full((T, len(muscle.wraps)), NO_WRAP)
            for slot in range(len(muscle.wraps)):
                for w, wrap in enumerate(muscle.wraps):
                    frames = [k for k in live if orders[k][slot] == w]
                    if frames:
                        self._apply_wrap(muscle, w, wrap, slot, frames, paths, X_WC[wrap.cylinder], results)
            still = []
            for k in live:
                length = _path_length(paths[k])
                lengths[k] = length
                if abs(length - last_length[k]) < 0.0005:
                    continue
                last_length[k] = length
                still.append(k)
                if (iteration == 0 and len(muscle.wraps) > 1 and results[k, 0] == NO_WRAP
                        and results[k, 1] == INSIDE_RADIUS):
                    orders[k][0], orders[k][1] = 1, 0
                    paths[k] = [e for e in paths[k] if not (e[0] == "wrap" and e[1] == 0)]
            live = still
            if not live:
                break
        return lengths, _padded_segments(paths)

    def _apply_wrap(self, muscle, w, wrap, slot, frames, paths, X_WC, results):
        """One wrap object over `frames`: its old points out, then each segment of its range
        tried in order, the first that cuts through the cylinder taken, else the wrap that
        lengthens the path least."""
        body = self.cylinders[wrap.cylinder].body
        first = wrap.first if wrap.first is not None else 0
        last = wrap.last if wrap.last is not None else len(muscle.points) - 1
        spans = {}
        for k in frames:
            paths[k] = [e for e in paths[k] if not (e[0] == "wrap" and e[1] == w)]
            path = paths[k]
            start = next(j for j, e in enumerate(path) if e[0] == "point" and e[1] == first)
            end = next(j for j, e in enumerate(path) if e[0] == "point" and e[1] == last)
            spans[k] = (start, end)
        best = {k: None for k in frames}
        best_change = {k: np.inf for k in frames}
        searching = set(frames)
        for offset in range(max(end - start for start, end in spans.values())):
            tried = []
            for k in frames:
                j = spans[k][0] + offset
                if k not in searching or j >= spans[k][1]:
                    continue
                a, b = paths[k][j], paths[k][j + 1]
                if not (a[0] == "wrap" and b[0] == "wrap" and a[1] == b[1]):
                    tried.append((k, j))
            if not tried:
                continue
            index = np.array([k for k, _ in tried])
            p1 = np.array([paths[k][j][3] for k, j in tried])
            p2 = np.array([paths[k][j + 1][3] for k, j in tried])
            code, r1, r2, arc = self._wrap(wrap.cylinder, X_WC[index], p1, p2, adjust=True)
            change = (np.linalg.norm(r1 - p1, axis=1) + arc + np.linalg.norm(p2 - r2, axis=1)
                      - np.linalg.norm(p2 - p1, axis=1))
            for n, (k, j) in enumerate(tried):
                results[k, slot] = code[n]
                if code[n] == MANDATORY_WRAP:
                    best[k] = (j, r1[n], r2[n], arc[n])
                    searching.discard(k)
                elif code[n] == WRAPPED and change[n] < best_change[k]:
                    best[k], best_change[k] = (j, r1[n], r2[n], arc[n]), change[n]
        for k, found in best.items():
            if found is not None:
                j, r1, r2, arc = found
                paths[k][j + 1:j + 1] = [("wrap", w, body, r1, 0.0), ("wrap", w, body, r2, arc)]

    # --- moment arms -------------------------------------------------------------------

    def _moment_arms(self, segments, X_WB, J_WB, G):
        """(T, N): the generalised forces of a unit tension, as coordinates' forces
        (G (T, nq, N): the plant's positions' derivatives by the coordinates)."""
        T, nv = J_WB.shape[0], J_WB.shape[-1]
        tau = np.zeros((T, nv))
        for body_a, p_a, body_b, p_b in segments:
            d = p_b - p_a
            length = np.linalg.norm(d, axis=1)
            valid = np.isfinite(length) & (length > 1e-12)
            u = np.where(valid[:, None], d / np.where(valid, length, 1.0)[:, None], 0.0)
            for body, p, sign in ((body_a, p_a, 1.0), (body_b, p_b, -1.0)):
                if body == "ground":
                    continue
                i = self._body_index[body]
                r = np.where(valid[:, None], p - X_WB[:, i, :3, 3], 0.0)
                f = sign * u
                tau += np.einsum("ti,tiv->tv", np.cross(r, f), J_WB[:, i, :3]) \
                    + np.einsum("ti,tiv->tv", f, J_WB[:, i, 3:])
        return np.einsum("tqn,tq->tn", G, tau)


def _padded_segments(paths: list[list]) -> list:
    """Each frame's path -> its segments as [(body_a, p_Wa (T, 3), body_b, p_Wb (T, 3))], one per
    position along the path and pair of bodies, NaN in the frames that lack it."""
    T = len(paths)
    segments = {}
    for k, path in enumerate(paths):
        for s, (a, b) in enumerate(zip(path[:-1], path[1:])):
            p_a, p_b = segments.setdefault((s, a[2], b[2]), (np.full((T, 3), np.nan), np.full((T, 3), np.nan)))
            p_a[k], p_b[k] = a[3], b[3]
    return [(body_a, p_a, body_b, p_b) for (_, body_a, body_b), (p_a, p_b) in segments.items()]


def _path_length(path) -> float:
    length = 0.0
    for a, b in zip(path[:-1], path[1:]):
        if a[0] == "wrap" and b[0] == "wrap" and a[1] == b[1]:
            length += b[4]
        else:
            length += float(np.linalg.norm(b[3] - a[3]))
    return length


# --- OpenSim's cylinder wrap, vectorised over n segments ----------------------------------

def _dot(a, b):
    return np.einsum("ni,ni->n", a, b)


def _normalize_or_zero(v):
    mag = np.linalg.norm(v, axis=-1)
    safe = np.where(mag >= _EPS, mag, 1.0)
    return np.where((mag >= _EPS)[..., None], v / safe[..., None], 0.0), mag


def _closest_on_line(pt, line_pt, line):
    v1, mag = _normalize_or_zero(pt - line_pt)
    v2, mag2 = _normalize_or_zero(np.broadcast_to(line, pt.shape))
    t = _dot(v1, v2) * mag
    with np.errstate(divide="ignore", invalid="ignore"):
        return line_pt + t[:, None] * v2, t / mag2


def _intersect_lines(p1, p2, p3, p4):
    """Closest points of lines p1p2 and p3p4: (on p1p2, its fraction s, on p3p4, t)."""
    v1, mag1 = _normalize_or_zero(p2 - p1)
    v2, mag2 = _normalize_or_zero(p4 - p3)
    cross = np.cross(v1, v2)
    denom = _dot(cross, cross)
    parallel = np.abs(denom) <= _ROUNDOFF
    denom = np.where(parallel, 1.0, denom)
    t = np.linalg.det(np.stack([p3 - p1, v1, cross], axis=1)) / denom
    s = np.linalg.det(np.stack([p3 - p1, v2, cross], axis=1)) / denom
    s = np.where(parallel, np.nan, s)
    t = np.where(parallel, np.nan, t)
    with np.errstate(invalid="ignore", divide="ignore"):
        return p1 + s[:, None] * v1, s / mag1, p3 + t[:, None] * v2, t / mag2


def _intersect_segment_plane(p1, p2, normal, d):
    v = p2 - p1
    dot = _dot(v, normal)
    ok = np.abs(dot) >= _LINE_EPSILON
    t = (-d - _dot(normal, p1)) / np.where(ok, dot, 1.0)
    ok &= (t >= -_LINE_EPSILON) & (t <= 1.0 + _LINE_EPSILON)
    return ok, p1 + t[:, None] * v


def _sign(x):
    return np.where(x >= 0.0, 1, -1)


def _distance2_to_axis(p):
    return p[:, 0] ** 2 + p[:, 1] ** 2


def wrap_line(p1, p2, radius: float, length: float, quadrant: str = "all", adjust: bool = False):
    """OpenSim's WrapCylinder::wrapLine for segments p1-p2 (n, 3) in the cylinder frame.

    Returns (code (n,), r1 (n, 3), r2 (n, 3), arc length (n,)): r1 and r2 the tangent
    points, meaningful where code is WRAPPED or MANDATORY_WRAP. `adjust` slides the
    tangent points to tangency with the helix (OpenSim does so only for paths with more
    than one wrap object).
    """
    p1, p2 = np.atleast_2d(p1).astype(float), np.atleast_2d(p2).astype(float)
    n = len(p1)
    r2sq = radius * radius
    axis = {"x": 0, "-x": 0, "y": 1, "-y": 1}.get(quadrant, 0)
    wrap_sign = {"x": 1, "-x": -1, "y": 1, "-y": -1}.get(quadrant, 0)
    constrained = wrap_sign != 0
    dn = np.broadcast_to(_DN, (n, 3))
    p0 = np.broadcast_to(_P0, (n, 3))
    code = np.full(n, WRAPPED)
    done = (_distance2_to_axis(p1) < r2sq) | (_distance2_to_axis(p2) < r2sq)
    code[done] = INSIDE_RADIUS
    start = np.broadcast_to([0.0, 0.0, -0.5 * length], (n, 3))
    end = np.broadcast_to([0.0, 0.0, 0.5 * length], (n, 3))
    near12, t12, near00, _ = _intersect_lines(p1, p2, start, end)
    with np.errstate(invalid="ignore"):
        hits = (np.sum((near12 - near00) ** 2, axis=1) < r2sq) & (t12 > 0.0) & (t12 < 1.0)
    if not constrained:
        code = np.where(done, code, np.where(hits, MANDATORY_WRAP, NO_WRAP))
        done = done | ~hits

    def tangent_candidates(p):
        on_axis, _ = _closest_on_line(p, p0, dn)
        v, dist_axis = _normalize_or_zero(p - on_axis)
        with np.errstate(invalid="ignore", divide="ignore"):
            sin_theta = radius / dist_axis
            d = radius * sin_theta
            foot = on_axis + d[:, None] * v
            d = np.sqrt(r2sq - d * d)
        u = np.cross(dn, v)
        return on_axis, dist_axis, foot + d[:, None] * u, foot - d[:, None] * u

    p11, p11_dist, r1a, r1b = tangent_candidates(p1)
    p22, p22_dist, r2a, r2b = tangent_candidates(p2)
    far_side = np.zeros(n, bool)
    long_wrap = np.zeros(n, bool)
    if constrained:
        s1, s2 = _sign(p1[:, axis]), _sign(p2[:, axis])
        either_on = (s1 == wrap_sign) | (s2 == wrap_sign)
        possible = (s1 != s2) & (_sign(near12[:, axis]) != wrap_sign)
        code = np.where(done | ~either_on, code,
                        np.where(hits, MANDATORY_WRAP, np.where(possible, WRAPPED, NO_WRAP)))
        done = done | (either_on & ~hits & ~possible)
        r1am, r1bm, r2am, r2bm = r1a - p11, r1b - p11, r2a - p22, r2b - p22
        with np.errstate(invalid="ignore"):
            alpha = np.arccos(_dot(r1am, r2bm) / (np.linalg.norm(r1am, axis=1) * np.linalg.norm(r2bm, axis=1)))
            beta = np.arccos(_dot(r1bm, r2am) / (np.linalg.norm(r1bm, axis=1) * np.linalg.norm(r2am, axis=1)))
            a_gt_b = alpha > beta
        a_on, b_on = _sign(r1a[:, axis]) == wrap_sign, _sign(r1b[:, axis]) == wrap_sign
        r2a_on, r2b_on = _sign(r2a[:, axis]) == wrap_sign, _sign(r2b[:, axis]) == wrap_sign
        # True: (r1b, r2a); False: (r1a, r2b) -- OpenSim's four cases.
        use_b = np.where(a_on & b_on, r2a_on,
                         np.where(a_on, False,
                                  np.where(b_on, True,
                                           np.where(r2a_on, True, np.where(r2b_on, False, ~a_gt_b)))))
        far_side = np.where(use_b, ~a_gt_b, a_gt_b)
        none_on = ~a_on & ~b_on & ~r2a_on & ~r2b_on
        far_side = np.where(none_on, True, far_side)
        r1 = np.where(use_b[:, None], r1b, r1a)
        r2 = np.where(use_b[:, None], r2a, r2b)
        sum_musc = (r1 - p1) + (r2 - p2)
        sum_r = (r1 - p11) + (r2 - p22)
        long_wrap = _dot(sum_r, sum_musc) < 0.0
    else:
        n1a, n1b = _normalize_or_zero(r1a - p11)[0], _normalize_or_zero(r1b - p11)[0]
        n2a, n2b = _normalize_or_zero(r2a - p22)[0], _normalize_or_zero(r2b - p22)[0]
        d1, d2, d3, d4 = _dot(n1a, n2a), _dot(n1a, n2b), _dot(n1b, n2a), _dot(n1b, n2b)
        choice = np.where((d1 > d2) & (d1 > d3) & (d1 > d4), 0,
                          np.where((d2 > d3) & (d2 > d4), 1, np.where(d3 > d4, 2, 3)))
        r1 = np.where((choice <= 1)[:, None], r1a, r1b)
        r2 = np.where((choice % 2 == 0)[:, None], r2a, r2b)

    # The apex of the wrap on the cylinder, from the segment's point that divides it as the
    # end points' distances from the axis do.
    with np.errstate(invalid="ignore", divide="ignore"):
        t = p11_dist / (p11_dist + p22_dist)
    mpt = p1 + t[:, None] * (p2 - p1)
    axispt, _ = _closest_on_line(mpt, p0, dn)
    l1, _ = _normalize_or_zero(p1 - axispt)
    l2, _ = _normalize_or_zero(p2 - axispt)
    plane_normal, _ = _normalize_or_zero(np.cross(l1, l2))
    vert1, _ = _normalize_or_zero(np.cross(dn, plane_normal))
    vert2, _ = _normalize_or_zero(np.cross(plane_normal, dn))
    apex1, apex2 = axispt + radius * vert1, axispt + radius * vert2
    first_closer = np.sum((mpt - apex1) ** 2, axis=1) < np.sum((mpt - apex2) ** 2, axis=1)
    apex = np.where((first_closer != far_side)[:, None], apex1, apex2)

    # Slide r1 and r2 along the cylinder to the plane through p1, p2 and the apex.
    uu, _ = _normalize_or_zero(p1 - apex)
    vv, _ = _normalize_or_zero(p2 - apex)
    plane_normal, _ = _normalize_or_zero(np.cross(uu, vv))
    d = -_dot(p1, plane_normal)
    for r, other in ((r1, p22), (r2, p11)):
        ok, rp = _intersect_segment_plane(r - 10.0 * dn, r + 10.0 * dn, plane_normal, d)
        # As OpenSim: the line through p11 with p22 as its direction (+-z, the axis being
        # z; zero leaves p11), and the slide kept if it lands nearer the other end.
        on_line, _ = _closest_on_line(rp, p11, p22)
        slide = ok & (np.sum((on_line - other) ** 2, axis=1) < np.sum((p11 - p22) ** 2, axis=1))
        r[slide] = rp[slide]

    half = 0.5 * length
    beyond = ((r1[:, 2] < -half) | (r1[:, 2] > half)) & ((r2[:, 2] < -half) | (r2[:, 2] > half))
    code = np.where(~done & beyond, NO_WRAP, code)
    done = done | beyond
    arc = np.zeros(n)
    live = ~done
    if live.any():
        arc[live] = _spiral(p1[live], p2[live], r1, r2, live, long_wrap[live], radius, adjust)
    return code, r1, r2, arc


def _spiral(p1, p2, r1_all, r2_all, live, long_wrap, radius, adjust):
    """OpenSim's _make_spiral_path: the helix length from r1 to r2 (adjusting them in place
    in r1_all/r2_all where `adjust`)."""
    r1, r2 = r1_all[live], r2_all[live]
    sense = np.where(long_wrap, -1.0, 1.0)
    pending = np.ones(len(p1), bool)
    iterations = np.zeros(len(p1), int)
    while True:
        axial = r2[:, 2] - r1[:, 2]
        uu = r1 * [1.0, 1.0, 0.0]
        vv = r2 * [1.0, 1.0, 0.0]
        theta = np.arctan2(np.cross(uu, vv)[:, 2], _dot(uu, vv))
        theta = np.where(long_wrap, 2.0 * np.pi - theta, theta)
        arc = np.hypot(radius * theta, axial)
        if not adjust:
            break
        segments = np.maximum((arc / 0.002).astype(int), 1)
        check = pending & (segments >= 2) & (iterations < _MAX_ADJUSTMENTS)
        if not check.any():
            break
        t = 1.0 / segments

        def helix(t):
            angle = sense * t * theta
            c, s = np.cos(angle), np.sin(angle)
            return np.column_stack([c * r1[:, 0] - s * r1[:, 1], s * r1[:, 0] + c * r1[:, 1],
                                    r1[:, 2] + t * axial])

        w1 = helix(t)
        moved1 = _adjust_tangent_point(p1, r1, w1) & check
        r1[moved1] = _adjusted(p1, r1, w1)[moved1]
        # OpenSim's second point comes from the helix of the r1 just moved.
        w2 = helix(1.0 - t)
        moved2 = _adjust_tangent_point(p2, r2, w2) & check
        r2[moved2] = _adjusted(p2, r2, w2)[moved2]
        moved = moved1 | moved2
        iterations[moved] += 1
        pending = moved
    r1_all[live], r2_all[live] = r1, r2
    return arc


def _adjust_tangent_point(p, r, w):
    pr, _ = _normalize_or_zero(r - p)
    rw, _ = _normalize_or_zero(w - r)
    alpha = np.arccos(np.clip(pr[:, 2], -1.0, 1.0))
    omega = np.arccos(np.clip(rw[:, 2], -1.0, 1.0))
    return np.abs(alpha - omega) > _TANGENCY


def _adjusted(p, r, w):
    dn = np.broadcast_to(_DN, p.shape)
    pa, _ = _closest_on_line(p, r, dn)
    wa, _ = _closest_on_line(w, r, dn)
    _, _, on_axis_line, _ = _intersect_lines(p, w, pa, wa)
    return r + 1.5 * (on_axis_line - r)
