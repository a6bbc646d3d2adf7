"""What each vehicle spent: the simulator's energy accounting (sim/energy/<vehicle>) beside the distance it went.

report.json's "energy", flat so that a sweep tabulates it (sweep.csv usbl_<key>): for each vehicle
<v>_propulsion_wh, <v>_hotel_wh, <v>_energy_wh (both), <v>_mean_propulsion_w over the run,
<v>_distance_m over ground (the UUV's in 3-D, the USV's on the surface, from the ground truth) and
<v>_propulsion_wh_per_km; and <v>_battery_wh, <v>_battery_left_pct from the last sample of its battery monitor
(<v>/sensors/battery, 1 Hz), and <v>_cutoff_s when its battery's cut-off left it dark (the simulator's energy
messages' dark_ns). The energy is the last message's: the simulator sends one at the run's end.
"""

from __future__ import annotations

import numpy as np

from coopnav.analysis.metrics import path_length

VEHICLES = ("uuv", "usv")


def vehicle_energy(run) -> dict:
    """{} for a recording without sim/energy/* (made before the simulator had it)."""
    out: dict = {}
    t0 = run.truth.t[0] if len(run.truth) else 0.0
    for v in VEHICLES:
        series = run.energy.get(v)
        if not series:
            continue
        t_end, propulsion_j, hotel_j, _ = series[-1]
        span = t_end - t0
        out[f"{v}_propulsion_wh"] = propulsion_j / 3600
        out[f"{v}_hotel_wh"] = hotel_j / 3600
        out[f"{v}_energy_wh"] = (propulsion_j + hotel_j) / 3600
        out[f"{v}_mean_propulsion_w"] = propulsion_j / span if span > 0 else 0.0
        truth = run.truth if v == "uuv" else run.usv_truth
        if len(truth) >= 2:
            p = truth.p if v == "uuv" else truth.p[:, :2]
            distance = float(path_length(p)[-1])
            out[f"{v}_distance_m"] = distance
            if distance > 0:
                out[f"{v}_propulsion_wh_per_km"] = propulsion_j / 3600 / (distance / 1000)
        battery = run.battery.get(v)
        if battery is not None and battery.capacity_wh > 0:  # what its battery monitor read last
            out[f"{v}_battery_wh"] = battery.capacity_wh
            out[f"{v}_battery_left_pct"] = battery.remaining_pct
        if v in run.cutoff_s:
            out[f"{v}_cutoff_s"] = run.cutoff_s[v]
    return out


def energy_series(run, vehicle: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t s, energy used so far Wh, propulsion power W) of one vehicle; empty arrays without its messages."""
    rows = np.array(run.energy.get(vehicle, []), dtype=float).reshape(-1, 4)
    return rows[:, 0], (rows[:, 1] + rows[:, 2]) / 3600, rows[:, 3]
