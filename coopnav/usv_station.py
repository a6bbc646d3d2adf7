"""Where a USV can keep station for a whole survey (usv_follower.station_m), and whether its USBL reaches it.

The station is the centre of the smallest circle around the survey's track vertices (the lines and
turns; the transit from the start is followed): along a straight leg the distance from a point is
largest at an end, so that circle holds the whole track. The USBL must reach the UUV at every point of
it: the slant range from the station to the UUV, whose depth is the seafloor's less the planned
altitude (or the planned depth), sampled every SAMPLE_M along the track.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass

SAMPLE_M = 5.0
MARGIN_M = 10.0  # station_range_m beyond the farthest track point, so that the survey starts inside it
Circle = tuple[float, float, float]  # north, east, radius (m)


def _circle_two(a, b) -> Circle:
    return (a[0] + b[0]) / 2, (a[1] + b[1]) / 2, math.dist(a, b) / 2


def _circle_three(a, b, c) -> Circle | None:
    """The circle through three points; None when they are on a line."""
    (ax, ay), (bx, by), (cx, cy) = a, b, c
    d = 2 * (ax * (by - cy) + bx * (cy - ay) + cx * (ay - by))
    if abs(d) < 1e-12:
        return None
    ux = ((ax * ax + ay * ay) * (by - cy) + (bx * bx + by * by) * (cy - ay) + (cx * cx + cy * cy) * (ay - by)) / d
    uy = ((ax * ax + ay * ay) * (cx - bx) + (bx * bx + by * by) * (ax - cx) + (cx * cx + cy * cy) * (bx - ax)) / d
    return ux, uy, math.dist((ux, uy), a)


def _inside(c: Circle, p, eps: float = 1e-7) -> bool:
    return math.dist((c[0], c[1]), p) <= c[2] + eps


def enclosing_circle(points) -> Circle:
    """The smallest circle holding every (north, east) point (Welzl's incremental form, a fixed shuffle)."""
    pts = [(float(n), float(e)) for n, e in points]
    if not pts:
        raise ValueError("no points")
    random.Random(0).shuffle(pts)
    c: Circle = (pts[0][0], pts[0][1], 0.0)
    for i, p in enumerate(pts):
        if _inside(c, p):
            continue
        c = (p[0], p[1], 0.0)
        for j in range(i):
            q = pts[j]
            if _inside(c, q):
                continue
            c = _circle_two(p, q)
            for k in range(j):
                r = pts[k]
                if not _inside(c, r):
                    c = _circle_three(p, q, r) or c
    return c


@dataclass(frozen=True)
class Station:
    north_m: float
    east_m: float
    radius_m: float  # the farthest track point, horizontally
    max_slant_m: float  # the farthest the UUV gets from the station along the track
    deepest_m: float  # the UUV's greatest depth along the track
    max_range_m: float  # the USBL's

    @property
    def reaches(self) -> bool:
        return self.max_slant_m < self.max_range_m

    @property
    def station_range_m(self) -> float:
        """A usv_follower.station_range_m for it: the farthest track point plus a margin, in 5 m steps."""
        return 5.0 * math.ceil((self.radius_m + MARGIN_M) / 5.0)


def survey_station(vertices, uuv_depth_at, max_range_m: float) -> Station:
    """vertices: the track's (north, east) in order; uuv_depth_at(north, east): the UUV's planned depth, m."""
    n0, e0, radius = enclosing_circle(vertices)
    slant, deepest = 0.0, 0.0
    for a, b in zip(vertices, vertices[1:], strict=False):
        steps = max(1, math.ceil(math.dist(a, b) / SAMPLE_M))
        for k in range(steps + 1):
            n, e = a[0] + (b[0] - a[0]) * k / steps, a[1] + (b[1] - a[1]) * k / steps
            depth = uuv_depth_at(n, e)
            deepest = max(deepest, depth)
            slant = max(slant, math.sqrt((n - n0) ** 2 + (e - e0) ** 2 + depth**2))
    return Station(n0, e0, radius, slant, deepest, max_range_m)
