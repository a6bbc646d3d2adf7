"""A USBL fix as Foxglove draws it (usv/usbl/viz/fix, foxglove.SceneUpdate, frame "map"): the fix, the ellipsoid its
covariance bounds at 95 %, the acoustic ray from the transceiver, and a trail of the fixes before it.

The ellipsoid is a sphere primitive scaled to the covariance's principal axes (diameters 2 sqrt(chi2 * lambda_i),
chi2 the 95 % quantile of three degrees of freedom) and turned onto its eigenvectors: where the fix's error should
lie 95 % of the time. It grows with the slant range (the angle noise times the range) and lies flat across the
line of sight, as the fix model says (fixmodel.py).
"""

from __future__ import annotations

import numpy as np
from foxglove import messages as fm

from coopnav import geometry
from coopnav.foxglove_parts import point, stamp

CHI2_3DOF_95 = 7.814727903251178  # 95 % quantile of chi-square, 3 degrees of freedom
FIX_COLOR = fm.Color(r=0.2, g=0.9, b=1.0, a=0.35)
RAY_COLOR = fm.Color(r=0.2, g=0.9, b=1.0, a=0.8)
TRAIL_COLOR = fm.Color(r=0.2, g=0.9, b=1.0, a=0.9)
TRAIL_DIAMETER_M = 0.3


def _pose(position, rotation: np.ndarray) -> fm.Pose:
    w, x, y, z = geometry.rot_to_quat(rotation)
    return fm.Pose(position=fm.Vector3(x=float(position[0]), y=float(position[1]), z=float(position[2])),
                   orientation=fm.Quaternion(x=float(x), y=float(y), z=float(z), w=float(w)))  # fmt: skip


def ellipsoid_axes(covariance: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The 95 % ellipsoid of a 3x3 covariance: its diameters along its axes, m, and the rotation whose columns are
    those axes (right-handed)."""
    eigenvalues, axes = np.linalg.eigh(0.5 * (covariance + covariance.T))
    if np.linalg.det(axes) < 0:
        axes[:, 2] = -axes[:, 2]
    return 2.0 * np.sqrt(CHI2_3DOF_95 * np.clip(eigenvalues, 0.0, None)), axes


def fix_scene(ping_id: int, sample_ns: int, position, covariance, transceiver, trail_s: float) -> fm.SceneUpdate:
    """The scene of one fix: entity "usbl/fix" (replaced by the next fix: the ellipsoid and the ray) and
    "usbl/fix/<ping>" (a dot that stays trail_s)."""
    at = stamp(sample_ns)
    cov = np.asarray(covariance, dtype=float).reshape(3, 3)
    diameters, axes = ellipsoid_axes(cov)
    sigma_m = float(np.sqrt(np.trace(cov)))
    latest = fm.SceneEntity(
        timestamp=at, frame_id="map", id="usbl/fix", frame_locked=False,
        metadata=[fm.KeyValuePair(key="ping_id", value=str(ping_id)),
                  fm.KeyValuePair(key="sigma_m", value=f"{sigma_m:.3f}")],
        spheres=[fm.SpherePrimitive(pose=_pose(position, axes), color=FIX_COLOR,
                                    size=fm.Vector3(x=float(diameters[0]), y=float(diameters[1]), z=float(diameters[2])))],
        lines=[fm.LinePrimitive(type=fm.LinePrimitiveLineType.LineStrip, pose=_pose((0, 0, 0), np.eye(3)),
                                thickness=2.0, scale_invariant=True, points=[point(transceiver), point(position)],
                                color=RAY_COLOR)],
    )  # fmt: skip
    dot = fm.SceneEntity(
        timestamp=at, frame_id="map", id=f"usbl/fix/{ping_id}", frame_locked=False,
        lifetime=fm.Duration.from_secs(trail_s),
        spheres=[fm.SpherePrimitive(pose=_pose(position, np.eye(3)), color=TRAIL_COLOR,
                                    size=fm.Vector3(x=TRAIL_DIAMETER_M, y=TRAIL_DIAMETER_M, z=TRAIL_DIAMETER_M))],
    )  # fmt: skip
    return fm.SceneUpdate(entities=[latest, dot] if trail_s > 0 else [latest])
