"""Rays against the seafloor heightfield: the DVL's and MBES's beams (World inherits this).

Bullet's ray test costs a fixed ~0.35 us per ray in pybullet (parsing, result tuples) plus a
part growing with the segment length (it does not stop at the first hit), so `cast` works in
segments and starts late; `cast_few` does the same for a handful of rays in plain floats.
Needs from its host: client (pybullet), terrain, terrain_id, _max_depth.
"""

from __future__ import annotations

import math

import numpy as np
import pybullet as pb

LATE_START_MIN_RAYS = 32  # rays per cast from which their late start pays off
RAY_START_MARGIN_M = 0.5  # rays start this far above the shallowest floor under them (heightfield rounding)


class SeafloorRays:
    def ray_batch(self, starts, ends) -> np.ndarray:
        """Hit fraction along each segment against the seafloor (1.0 = no hit)."""
        return np.array(self.ray_fractions(starts, ends))

    def ray_fractions(self, starts, ends) -> list[float]:
        if len(starts) == 0:
            return []
        results = pb.rayTestBatch(starts, ends, physicsClientId=self.client)
        terrain = self.terrain_id
        return [r[2] if r[0] == terrain else 1.0 for r in results]

    def cast(self, origin, dirs, max_range_m: float) -> np.ndarray:
        """Range (m) to the seafloor along unit map directions from origin; inf = no hit.

        Bullet's cost grows with segment length (it does not stop at the first hit), so the
        rays are cast in segments: first a little beyond the expected floor, then the misses
        continue over segments of doubling length up to max_range. The first hit on a
        segment after misses on all earlier ones is the first hit of the ray. The first
        segment also starts late: where the ray reaches the shallowest seafloor under its
        footprint (nothing above that level can be hit).
        """
        origin = np.asarray(origin, dtype=float)
        n = len(dirs)
        floor = self.terrain.depth_at_point(float(origin[0]), float(origin[1]))
        height = max((floor if math.isfinite(floor) else self._max_depth) - float(origin[2]), 1.0)
        end = np.minimum(max_range_m, 1.2 * height / np.maximum(dirs[:, 2], 0.05) + 5.0)
        # (worth its own cost for a multibeam fan only, not for the DVL's four beams)
        start = self._first_possible_hit(origin, dirs, end) if n >= LATE_START_MIN_RAYS else np.zeros(n)
        ranges = np.full(n, np.inf)
        todo = np.arange(n)
        while len(todo):
            s, e, d = start[todo], end[todo], dirs[todo]
            frac = np.ones(len(todo))
            cast = e > s  # a segment wholly above the shallowest floor cannot hit: not cast
            frac[cast] = self.ray_batch(origin + d[cast] * s[cast, None], origin + d[cast] * e[cast, None])
            hit = frac < 1.0
            ranges[todo[hit]] = s[hit] + frac[hit] * (e[hit] - s[hit])
            more = ~hit & (e < max_range_m)
            todo = todo[more]
            start[todo] = end[todo]
            end[todo] = np.minimum(max_range_m, 2.0 * end[todo])
        return ranges

    def cast_few(self, origin, dirs, max_range_m: float) -> list[float]:
        """`cast` for a handful of rays (the DVL's four) in plain floats, without the late
        start: the same segments, so the same ranges, without numpy's per-call cost."""
        ox, oy, oz = (float(c) for c in origin)
        floor = self.terrain.depth_at_point(ox, oy)
        height = max((floor if math.isfinite(floor) else self._max_depth) - oz, 1.0)
        start = [0.0] * len(dirs)
        end = [min(max_range_m, 1.2 * height / max(d[2], 0.05) + 5.0) for d in dirs]
        ranges = [math.inf] * len(dirs)
        todo = list(range(len(dirs)))
        while todo:
            cast = [i for i in todo if end[i] > start[i]]
            starts = [
                (ox + dirs[i][0] * start[i], oy + dirs[i][1] * start[i], oz + dirs[i][2] * start[i])
                for i in cast
            ]
            ends = [
                (ox + dirs[i][0] * end[i], oy + dirs[i][1] * end[i], oz + dirs[i][2] * end[i]) for i in cast
            ]
            fractions = dict(zip(cast, self.ray_fractions(starts, ends), strict=True))
            more = []
            for i in todo:
                f = fractions.get(i, 1.0)
                if f < 1.0:
                    ranges[i] = start[i] + f * (end[i] - start[i])
                elif end[i] < max_range_m:
                    more.append(i)
                    start[i], end[i] = end[i], min(max_range_m, 2.0 * end[i])
            todo = more
        return ranges

    def _first_possible_hit(self, origin: np.ndarray, dirs: np.ndarray, end: np.ndarray) -> np.ndarray:
        """Distance along each ray (up to `end`) before which it cannot meet the seafloor."""
        tips = origin[:2] + dirs[:, :2] * end[:, None]
        north, east = tips[:, 0], tips[:, 1]
        top = self.terrain.shallowest_in(
            min(float(north.min()), float(origin[0])), max(float(north.max()), float(origin[0])),
            min(float(east.min()), float(origin[1])), max(float(east.max()), float(origin[1])),
        )  # fmt: skip
        if not math.isfinite(top):
            return np.zeros(len(dirs))
        drop = top - RAY_START_MARGIN_M - float(origin[2])  # how far below the origin the shallowest floor is
        down = dirs[:, 2] > 1e-6
        start = np.zeros(len(dirs))
        start[down] = np.clip(drop / dirs[down, 2], 0.0, end[down])
        return start
