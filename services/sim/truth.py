"""Ground-truth series (analysis and the link emulator only) and the terrain grid message."""

from __future__ import annotations

from coopnav.schemas import msgs

# Per sample: position 3, quaternion 4, velocity map 3, velocity body 3, angular velocity 3, current 3.
_SLICES = {"position_m": (0, 3), "orientation_wxyz": (3, 7), "velocity_map_mps": (7, 10),
           "velocity_body_mps": (10, 13), "angular_velocity_body_radps": (13, 16), "current_map_mps": (16, 19)}  # fmt: skip
_WIDTH = 19


def row(position, quat_wxyz, velocity_map, velocity_body, omega_body, current_map) -> tuple[float, ...]:
    """One physics step's state as a series row, laid out as _SLICES says."""
    return (*position, *quat_wxyz, *velocity_map, *velocity_body, *omega_body, *current_map)


class TruthSeries:
    """Every physics step's state of one vehicle, packed into one GroundTruthSeries per period."""

    def __init__(self, vehicle: str):
        self.vehicle = vehicle
        self.rows: list[tuple[float, ...]] = []  # _WIDTH floats per step, as _SLICES lays them out
        self.t_ns: list[int] = []

    def append(self, t_ns: int, state) -> None:
        """A VehicleState (arrays) as one row."""
        self.append_row(
            t_ns,
            row(
                state.position,
                state.quat,
                state.velocity_map,
                state.velocity_body,
                state.omega_body,
                state.current_map,
            ),
        )

    def append_row(self, t_ns: int, row: tuple[float, ...]) -> None:
        self.rows.append(row)
        self.t_ns.append(t_ns)

    def __len__(self) -> int:
        return len(self.t_ns)

    def flush(self):
        """The buffered samples as one message (None if there are none); the buffer empties."""
        n = len(self.t_ns)
        if n == 0:
            return None
        msg = msgs.GroundTruthSeries(vehicle=self.vehicle, sample_ns=self.t_ns)
        msg.header.frame_id = "map"
        rows = self.rows
        for field, (a, b) in _SLICES.items():
            getattr(msg, field).extend([x for row in rows for x in row[a:b]])
        self.t_ns, self.rows = [], []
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
