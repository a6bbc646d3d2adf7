"""Ground-truth messages (analysis only) and the terrain grid message."""

from __future__ import annotations

from coopnav.geometry import set_quat, set_vec
from coopnav.schemas import msgs


def truth_msg(vehicle: str, state):
    msg = msgs.GroundTruth(vehicle=vehicle)
    msg.header.frame_id = "map"
    set_vec(msg.pose.position, state.position)
    set_quat(msg.pose.orientation, state.quat)
    set_vec(msg.velocity_map, state.velocity_map)
    set_vec(msg.velocity_body, state.velocity_body)
    set_vec(msg.angular_velocity_body, state.omega_body)
    set_vec(msg.current_map, state.current_map)
    return msg


def terrain_msg(terrain):
    msg = msgs.TerrainGrid(
        rows=terrain.rows,
        cols=terrain.cols,
        cell_size_m=terrain.cell_m,
        origin_north_m=terrain.origin_north_m,
        origin_east_m=terrain.origin_east_m,
        source=terrain.source,
    )
    msg.header.frame_id = "map"
    msg.depth_m.extend(terrain.depth.astype("float32").ravel().tolist())
    return msg
