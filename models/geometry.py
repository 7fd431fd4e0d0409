"""Simple visual geometry for a skeleton: capsules along segments, ellipsoids
for the trunk, pelvis and end segments, sized from mass and joint layout.

Only for display (Meshcat); dynamics use the bodies' inertias.
"""

from __future__ import annotations

import numpy as np

from drakecap.models.skeleton import Geometry, Skeleton

# Soft-tissue density (kg/m^3) that turns segment mass into a display radius.
_DENSITY = 1000.0
_MIN_RADIUS = 0.01
_MAX_RADIUS = 0.09


def default_geometry(skeleton: Skeleton, body_name: str) -> list[Geometry]:
    """Capsule to the one child joint, ellipsoid around several or none."""
    body = skeleton.body(body_name)
    # Light bodies (a patella) hang off a segment without extending it.
    p_BJ = [np.array(j.X_PF.translation) for j in skeleton.joints
            if j.parent == body_name and skeleton.body(j.child).mass >= 0.1]
    p_BJ = [p for p in p_BJ if np.linalg.norm(p) > 1e-3]
    if len(p_BJ) == 1:
        length = float(np.linalg.norm(p_BJ[0]))
        radius = np.sqrt(body.mass / (_DENSITY * np.pi * length))
        return [Geometry(kind="capsule", p_BA=[0.0, 0.0, 0.0], p_BZ=p_BJ[0].tolist(),
                         radius=float(np.clip(0.6 * radius, _MIN_RADIUS, _MAX_RADIUS)))]
    if p_BJ:
        points = np.vstack([np.zeros(3), *p_BJ, np.array(body.p_BBcm)])
        centre = 0.5 * (points.min(axis=0) + points.max(axis=0))
        radii = 0.5 * (points.max(axis=0) - points.min(axis=0)) + 0.03
        return [Geometry(kind="ellipsoid", p_BA=centre.tolist(), radii=radii.tolist())]
    radius = (3.0 * body.mass / (4.0 * np.pi * _DENSITY)) ** (1.0 / 3.0)
    radius = float(np.clip(radius, _MIN_RADIUS, _MAX_RADIUS))
    return [Geometry(kind="ellipsoid", p_BA=list(body.p_BBcm), radii=[radius] * 3)]
