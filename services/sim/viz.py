"""Foxglove views: the seafloor mesh and vehicle models (SceneUpdate), vehicle frames (FrameTransforms).

Frames: map -> uuv/base, map -> usv/base, and view -> map (map turned 180 deg about north):
pick "view" as the display frame in Foxglove's 3D panel to see the NED map z-up, sea
surface above the seafloor.
"""

from __future__ import annotations

import numpy as np
from foxglove import messages as fm

from coopnav.foxglove_parts import stamp
from services.sim.terrain import Terrain


def _pose(position=(0.0, 0.0, 0.0), quat_wxyz=(1.0, 0.0, 0.0, 0.0)) -> fm.Pose:
    w, x, y, z = (float(v) for v in quat_wxyz)
    px, py, pz = (float(v) for v in position)
    return fm.Pose(position=fm.Vector3(x=px, y=py, z=pz), orientation=fm.Quaternion(x=x, y=y, z=z, w=w))


def terrain_mesh(terrain: Terrain, spacing_m: float) -> fm.TriangleListPrimitive:
    """The seafloor downsampled to ~spacing_m, as an indexed triangle list coloured by depth."""
    step = max(1, int(round(spacing_m / terrain.cell_m)))
    d = terrain.depth[::step, ::step]
    rows, cols = d.shape
    north = terrain.origin_north_m + np.arange(rows) * terrain.cell_m * step
    east = terrain.origin_east_m + np.arange(cols) * terrain.cell_m * step
    lo, hi = float(d.min()), float(d.max())
    points, colors = [], []
    for i in range(rows):
        for j in range(cols):
            points.append(fm.Point3(x=float(north[i]), y=float(east[j]), z=float(d[i, j])))
            s = (d[i, j] - lo) / (hi - lo) if hi > lo else 0.5
            colors.append(fm.Color(r=0.9 - 0.7 * s, g=0.75 - 0.45 * s, b=0.35 + 0.4 * s, a=1.0))
    idx = np.arange(rows * cols).reshape(rows, cols)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    c, e = idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    indices = np.stack([a, b, c, c, b, e], axis=1).ravel().tolist()
    return fm.TriangleListPrimitive(pose=_pose(), points=points, colors=colors, indices=indices)


def scene(terrain: Terrain, uuv_geometry, usv_geometry, now_ns: int, spacing_m: float) -> fm.SceneUpdate:
    ts = stamp(now_ns)
    seafloor = fm.SceneEntity(
        timestamp=ts,
        frame_id="map",
        id="seafloor",
        frame_locked=False,
        triangles=[terrain_mesh(terrain, spacing_m)],
    )
    uuv = fm.SceneEntity(
        timestamp=ts,
        frame_id="uuv/base",
        id="uuv",
        frame_locked=True,
        cubes=[
            fm.CubePrimitive(
                pose=_pose(),
                size=fm.Vector3(
                    x=uuv_geometry.length_m, y=uuv_geometry.diameter_m, z=uuv_geometry.diameter_m
                ),
                color=fm.Color(r=1.0, g=0.85, b=0.1, a=1.0),
            )
        ],
    )
    hull_y = usv_geometry.beam_m / 2 - 0.2
    usv = fm.SceneEntity(
        timestamp=ts,
        frame_id="usv/base",
        id="usv",
        frame_locked=True,
        cubes=[
            fm.CubePrimitive(
                pose=_pose((0.0, side * hull_y, 0.25)),
                size=fm.Vector3(x=usv_geometry.length_m, y=0.4, z=0.4),
                color=fm.Color(r=0.9, g=0.3, b=0.2, a=1.0),
            )
            for side in (-1, 1)
        ],
    )
    return fm.SceneUpdate(entities=[seafloor, uuv, usv])


def transforms(uuv_state, usv_state, now_ns: int) -> fm.FrameTransforms:
    """Anything with .position (NED) and .quat (w, x, y, z): a VehicleState, or the world's
    bodies (plain floats, cheaper)."""
    ts = stamp(now_ns)
    view = fm.FrameTransform(
        timestamp=ts,
        parent_frame_id="view",
        child_frame_id="map",
        translation=fm.Vector3(x=0.0, y=0.0, z=0.0),
        rotation=fm.Quaternion(x=1.0, y=0.0, z=0.0, w=0.0),
    )
    out = [view]
    for child, s in (("uuv/base", uuv_state), ("usv/base", usv_state)):
        px, py, pz = (float(v) for v in s.position)
        w, x, y, z = (float(v) for v in s.quat)
        out.append(
            fm.FrameTransform(
                timestamp=ts,
                parent_frame_id="map",
                child_frame_id=child,
                translation=fm.Vector3(x=px, y=py, z=pz),
                rotation=fm.Quaternion(x=x, y=y, z=z, w=w),
            )
        )
    return fm.FrameTransforms(transforms=out)
