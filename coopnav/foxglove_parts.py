"""The pieces of Foxglove's messages (foxglove-sdk) from ours: a sim-time stamp in ns, a point in metres, an (r, g, b, a)
colour. Every service that draws for Foxglove (the simulator's scene, the navigation's poses and loop lines, the USBL
fixes, the acoustic link) builds them here."""

from __future__ import annotations

from foxglove import messages as fm

NS_PER_S = 1_000_000_000


def stamp(t_ns: int) -> fm.Timestamp:
    t_ns = int(t_ns)
    return fm.Timestamp(sec=t_ns // NS_PER_S, nsec=t_ns % NS_PER_S)


def point(p) -> fm.Point3:
    return fm.Point3(x=float(p[0]), y=float(p[1]), z=float(p[2]))


def color(rgba: tuple[float, float, float, float]) -> fm.Color:
    r, g, b, a = rgba
    return fm.Color(r=r, g=g, b=b, a=a)
