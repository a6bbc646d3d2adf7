"""Typed, layered configuration: code defaults -> scenario file -> CLI (--set key=value).

A scenario file (TOML, deploy/scenarios/) has one [scenario] table and one
[nodes.<node-id>] block per process; the service's own settings live in
[nodes.<node-id>.config] and are validated by that service's pydantic model.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    PrivateAttr,
    ValidationError,
    model_validator,
)

from coopnav import DEPLOY_DIR

MAP_FRAME_FIELDS = ("geodetic_origin", "map_crs", "map_crs_origin_m")  # [scenario]: where the map is on Earth
RECORDER = "recorder"  # the recorder's node id: started first, stopped last
STOP_TIMEOUT_S = 5.0
RECORDER_STOP_TIMEOUT_S = 30.0


EXIT_CONFIG = 2  # a service's exit code for a bad config: the supervisor and systemd do not restart it


class ConfigError(Exception):
    """A configuration problem, rendered as one readable line."""


class StrictModel(BaseModel):
    """Base of every config model: unknown keys are errors, not silently ignored."""

    model_config = ConfigDict(extra="forbid", validate_default=True)


def _usable_cast(points):
    """A config's sound-speed cast is refused at load, in one line, unless it makes a profile."""
    if points is not None:
        from coopnav.acoustic.sound_speed import SoundSpeedProfile  # numpy: only for a scenario with a cast

        SoundSpeedProfile(points)  # its ValueError says what is wrong
    return points


# A config field holding a sound-speed cast: (depth m, speed m/s) points (coopnav.acoustic.sound_speed), or
# None for a constant speed.
CastPoints = Annotated[list[tuple[float, float]] | None, AfterValidator(_usable_cast)]


class ScenarioMeta(StrictModel):
    name: str = "unnamed"
    description: str = ""
    seed: int = Field(1, ge=0, description="drives every noise stream")
    duration_s: float = Field(600.0, gt=0, description="simulated seconds before the run ends")
    speed: str = Field("max", description='"max" (lock-step, as fast as consumers keep up) or a real-time factor')
    sensor_profile: Literal["low-cost", "high-cost"] = "high-cost"
    link_profile: str = "ideal"
    end_on_mission_complete: bool = Field(
        True, description="end the run (sim.end_after_mission_complete_s) after the UUV's mission completes, or "
        "after a return home (the battery's, a ground station's) finds it home on the surface, or after its "
        "battery's cut-off leaves it dark",
    )
    stall_timeout_s: float = Field(
        120.0, gt=0, description="at --speed max, wall seconds without sim-time progress before coopnav up fails "
        "the run, naming the node the lock-step waits for (a lost route or a hung service, not a slow one)",
    )
    # lat, lon (deg) of the map origin. Unset: where the survey grid's CRS puts it when the simulator runs on
    # a grid with one (Scenario._map_frame_from_the_grid), else the East Sea, as in the paper.
    geodetic_origin: tuple[float, float] = (37.5, 129.5)
    # The map frame's projected CRS (WKT or "EPSG:n", in metres) and the map origin's (easting, northing) in
    # it: map (north, east) is (E0 + east, N0 + north) there (coopnav.geoframe). Set both or neither. Unset:
    # the survey grid's when the simulator runs on a grid with a CRS, else none: the flat-earth tangent plane
    # at geodetic_origin. Set without geodetic_origin: that is the map origin's latitude/longitude in the CRS.
    map_crs: str | None = None
    map_crs_origin_m: tuple[float, float] | None = None
    # The water's sound-speed cast, (depth m, speed m/s) points (coopnav.acoustic.sound_speed): the default of
    # the link's arrival times (acoustic_link.sound_speed_profile) and of the simulator's USBL pings
    # (sim.sensors.usbl_sound_speed_profile); a node's own key overrides it. None: each uses its constant speed.
    # What the vehicles believe (owtt.sound_speed_profile, sim.sensors.usbl_assumed_sound_speed_mps) is theirs.
    sound_speed_profile: CastPoints = None
    # The survey mission the launch uploads over MAVLink (validated by coopnav.mission).
    mission: dict[str, Any] = Field(default_factory=dict)
    _origin_from: str = PrivateAttr("default")  # "scenario" (set there), "default", or the grid it came from
    _given: frozenset[str] = PrivateAttr(frozenset())  # fields the file (or overrides) set, before derivation

    @property
    def geodetic_origin_from(self) -> str:
        return self._origin_from

    @model_validator(mode="after")
    def _map_crs_usable(self):
        """A map CRS set here (or in the scenario file `coopnav up` writes): a projected CRS in metres, kept
        as its WKT, with the map origin's grid coordinates; pyproj is imported only then."""
        self._given = frozenset(self.model_fields_set)  # before the validators fill in derived fields
        if self.map_crs is None:
            if self.map_crs_origin_m is not None:
                raise ValueError("scenario.map_crs_origin_m needs scenario.map_crs, the CRS it is in")
            return self
        if self.map_crs_origin_m is None:
            raise ValueError("scenario.map_crs needs scenario.map_crs_origin_m, the map origin's easting and "
                             "northing in it")  # fmt: skip
        from pyproj.exceptions import ProjError

        from coopnav.geoframe import to_lat_lon
        from services.sim.bathymetry import TerrainError
        from services.sim.bathymetry_crs import projected_crs_wkt

        try:
            self.map_crs = projected_crs_wkt(self.map_crs, "scenario.map_crs")
            if "geodetic_origin" not in self._given:
                self.geodetic_origin = to_lat_lon(self.map_crs, *self.map_crs_origin_m)
                self._origin_from = "scenario.map_crs"
        except TerrainError as e:
            raise ValueError(str(e)) from None
        except ProjError as e:
            (e0, n0), why = self.map_crs_origin_m, " ".join(str(e).split())
            raise ValueError(f"scenario.map_crs_origin_m (easting {e0}, northing {n0}) has no latitude/"
                             f"longitude in scenario.map_crs ({why})") from None  # fmt: skip
        return self


class NodeLaunch(StrictModel):
    service: str = ""  # defaults to the part of the node id before "-"
    instance: str = ""
    enabled: bool = True
    after: list[str] = Field(default_factory=list)
    restart: Literal["no", "on-failure", "always"] = "on-failure"
    restart_sec: float = Field(0.5, ge=0)
    start_limit_burst: int = Field(3, ge=0)
    start_limit_interval_s: float = Field(30.0, gt=0)
    # "background": the OS runs it only on CPU the rest leaves free (Linux SCHED_IDLE; systemd
    # CPUSchedulingPolicy=idle). For nodes no command waits on (the recorder, estimators the
    # autopilot does not steer by, the MAVLink gateway): at --speed max the simulator's command
    # round trip then gets the cores first, and the lock-step still bounds how far they lag.
    cpu_class: Literal["normal", "background"] = "normal"
    # SIGTERM to SIGKILL (systemd TimeoutStopSec). Unset: 5 s, and 30 s for the recorder, which
    # writes the end of its file on the way out (a killed recorder leaves an unfinished MCAP).
    stop_timeout_s: float | None = Field(None, gt=0)
    config: dict[str, Any] = Field(default_factory=dict)

    def stop_timeout(self, node_id: str) -> float:
        if self.stop_timeout_s is not None:
            return self.stop_timeout_s
        return RECORDER_STOP_TIMEOUT_S if node_id == RECORDER else STOP_TIMEOUT_S


class Scenario(StrictModel):
    scenario: ScenarioMeta = Field(default_factory=ScenarioMeta)
    nodes: dict[str, NodeLaunch] = Field(default_factory=dict)
    path: str = ""
    _overridden: bool = PrivateAttr(False)  # command-line overrides (--set, --duration, --speed) applied

    @property
    def where(self) -> str:
        """Where this configuration came from, for error lines: the file, and whether overrides changed it."""
        return with_overrides(self.path) if self._overridden else self.path or "<defaults>"

    def node(self, node_id: str) -> NodeLaunch:
        return self.nodes.get(node_id, NodeLaunch())

    @model_validator(mode="after")
    def _map_frame_from_the_grid(self):
        """An unset geodetic origin and map CRS are the survey grid's, here, so that every process that loads
        the scenario (and the scenario file `coopnav up` writes for them and records) builds the same frame.

        On a grid with a CRS the map frame is the grid's plane, its origin where the terrain puts the map
        origin; a geodetic_origin set in [scenario] is then only checked against that point (within
        grid_origin.ORIGIN_TOLERANCE_M, by the simulator's config), not used to convert positions."""
        meta = self.scenario
        given = meta._given
        if "geodetic_origin" in given:
            meta._origin_from = "scenario"
        wanted = "geodetic_origin" not in given or meta.map_crs is None
        if wanted and any(_runs_on_a_grid(n) for n in self.nodes.values()):  # else no pyproj import
            from services.sim.grid_origin import scenario_grid_origin  # the simulator's terrain settles it

            found = scenario_grid_origin(self.nodes)
            if found is not None and "geodetic_origin" not in given:
                meta.geodetic_origin, meta._origin_from = found.lat_lon, found.what
            if found is not None and meta.map_crs is None:
                meta.map_crs, meta.map_crs_origin_m = found.crs_wkt, found.grid_xy
        return self

    def as_written(self) -> dict[str, Any]:
        """The scenario for overrides to change: the map frame's fields it did not set (derived from a survey
        grid, or defaults) are left out, to be derived again from the terrain the overrides leave."""
        derived = set(MAP_FRAME_FIELDS) - self.scenario._given
        exclude: dict[str, Any] = {"path": True, "scenario": derived} if derived else {"path": True}
        return self.model_dump(mode="json", exclude=exclude)


def _runs_on_a_grid(launch: NodeLaunch) -> bool:
    terrain = launch.config.get("terrain")
    return isinstance(terrain, dict) and terrain.get("source") == "grid"


def with_overrides(path: str) -> str:
    return f"{path or '<defaults>'} (with overrides)"


def format_validation_error(where: str, err: ValidationError, prefix: str = "") -> str:
    first = err.errors()[0]
    loc = ".".join(str(p) for p in first["loc"])
    loc = f"{prefix}.{loc}" if prefix and loc else (prefix or loc)
    extra = f" (+{err.error_count() - 1} more)" if err.error_count() > 1 else ""
    return f"{where}: {loc}: {first['msg']}{extra}"


def scenario_path(name_or_file: str | None) -> Path:
    if not name_or_file:
        name_or_file = "paper-high"
    p = Path(name_or_file)
    if p.suffix == ".toml" or p.exists():
        return p
    return DEPLOY_DIR / "scenarios" / f"{name_or_file}.toml"


def _read_scenario_toml(path: Path, seen: tuple[Path, ...] = ()) -> dict[str, Any]:
    """A scenario file's tables; with `base = "NAME or FILE"` at its top, laid over that scenario's (tables
    merged key by key, any other value replaced; a relative file is relative to this one)."""
    if not path.exists():
        raise ConfigError(f"{path}: scenario file not found")
    try:
        with open(path, "rb") as f:
            raw = tomllib.load(f)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: not valid TOML: {e}") from None
    base = raw.pop("base", None)
    if base is None:
        return raw
    if not isinstance(base, str) or not base:
        raise ConfigError(f"{path}: base: expected a scenario name or file, got {base!r}")
    base_path = path.parent / base if base.endswith(".toml") else scenario_path(base)  # a name: deploy/scenarios
    if base_path.resolve() in seen + (path.resolve(),):
        raise ConfigError(f"{path}: base: {base!r} includes itself")
    return _merged(_read_scenario_toml(base_path, seen + (path.resolve(),)), raw)


def _merged(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in over.items():
        out[key] = _merged(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out


def load_scenario(name_or_file: str | None) -> Scenario:
    path = scenario_path(name_or_file)
    raw = _read_scenario_toml(path)
    try:
        sc = Scenario.model_validate(raw)
    except ValidationError as e:
        raise ConfigError(format_validation_error(str(path), e)) from None
    for nid, launch in sc.nodes.items():
        if not launch.service:
            launch.service = nid.split("-", 1)[0]
        if not launch.instance and "-" in nid:
            launch.instance = nid.split("-", 1)[1]
    sc.path = str(path)
    return sc


def parse_override(text: str) -> tuple[list[str], Any]:
    """`a.b=3` -> (["a", "b"], 3); values are TOML literals, else strings."""
    if "=" not in text:
        raise ConfigError(f"--set {text!r}: expected KEY=VALUE")
    key, value = text.split("=", 1)
    try:
        parsed = tomllib.loads(f"v = {value}")["v"]
    except tomllib.TOMLDecodeError:
        parsed = value
    return key.strip().split("."), parsed


def apply_overrides(data: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    for text in overrides:
        path, value = parse_override(text)
        d = data
        for p in path[:-1]:
            d = d.setdefault(p, {})
        d[path[-1]] = value
    return data


def build_config(model: type[BaseModel], scenario: Scenario, node_id: str, overrides: list[str] = ()):
    """Validate a node's effective config; raises ConfigError with one readable line."""
    data = dict(scenario.node(node_id).config)
    data = apply_overrides(data, list(overrides))
    try:
        return model.model_validate(data, context={"scenario": scenario.scenario})
    except ValidationError as e:
        return _raise(scenario.where, e, f"nodes.{node_id}.config")


def _raise(where: str, e: ValidationError, prefix: str):
    raise ConfigError(format_validation_error(where, e, prefix)) from None
