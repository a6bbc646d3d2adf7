"""Shared fixtures: a real router on a free port, and process helpers."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from coopnav.bus import free_port

ROOT = Path(__file__).resolve().parents[1]
# The suite's own cache of predicted coverage (coopnav/analysis/prediction_cache.py), shared by its runs and the
# processes they start, apart from the user's.
if "COOPNAV_CACHE_DIR" not in os.environ:
    os.environ["COOPNAV_CACHE_DIR"] = tempfile.mkdtemp(prefix="coopnav-test-cache-")


def child_env(router: str) -> dict[str, str]:
    env = dict(os.environ)
    env["COOPNAV_ROUTER"] = router
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH", "")]))
    return env


def spawn(args: list[str], router: str, log: Path | None = None) -> subprocess.Popen:
    out = open(log, "wb") if log else subprocess.DEVNULL  # noqa: SIM115
    return subprocess.Popen(
        [sys.executable, *args], env=child_env(router), stdout=out, stderr=subprocess.STDOUT, cwd=ROOT,
        start_new_session=True,
    )


def stop(proc: subprocess.Popen, timeout: float = 5.0) -> tuple[int, float]:
    """SIGTERM, then return (exit code, seconds it took)."""
    t0 = time.monotonic()
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    try:
        code = proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        code = proc.wait()
    return code, time.monotonic() - t0


@pytest.fixture
def router():
    """A real Zenoh router process; yields its endpoint."""
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    proc = spawn(["-m", "services.router", "--listen", endpoint], endpoint)
    from coopnav import bus

    with bus.open_session(endpoint) as s:  # retries until the router listens
        s.close()
    yield endpoint
    stop(proc)


def wait_alive(endpoint: str, nodes: set[str], timeout: float = 30.0) -> set[str]:
    """Block until every node in `nodes` holds its liveliness token."""
    import zenoh

    from coopnav import bus

    seen: set[str] = set()

    def on(sample):
        if sample.kind == zenoh.SampleKind.PUT:
            seen.add(str(sample.key_expr).rsplit("/", 1)[-1])

    with bus.open_session(endpoint) as s:
        sub = s.liveliness().declare_subscriber("sys/alive/*", on, history=True)
        deadline = time.monotonic() + timeout
        while not nodes <= seen and time.monotonic() < deadline:
            time.sleep(0.05)
        sub.undeclare()
    return seen


def coopnav_up(scenario: Path, out: Path, sets: list[str], duration_s: float, plots: bool = True) -> subprocess.CompletedProcess:
    """`coopnav up` of a scenario file with --set overrides, quiet, on a free port (a whole-system test)."""
    return subprocess.run(
        [sys.executable, "-m", "coopnav.cli", "up", "--scenario", str(scenario), "--duration", f"{duration_s:g}",
         "--out", str(out), "--port", str(free_port()), "--quiet", *([] if plots else ["--no-plots"]),
         *(a for kv in sets for a in ("--set", kv))],
        capture_output=True, text=True, timeout=300, cwd=ROOT,
    )  # fmt: skip


def coop_usbl_run(tmp_path: Path, sets: list[str], duration_s: float):
    """paper-high without the terrain navigation, run with --set overrides: (run dir, the USBL fix packets the
    UUV received, the cooperative navigation's UsblFactorEvents), for the USBL estimation tests."""
    from coopnav.recording import iter_records

    text = (ROOT / "deploy" / "scenarios" / "paper-high.toml").read_text()
    text = text.replace("[nodes.uuv_nav-terrain]\n", "[nodes.uuv_nav-terrain]\nenabled = false\n")
    (tmp_path / "coop.toml").write_text(text)
    r = coopnav_up(tmp_path / "coop.toml", tmp_path / "run", sets, duration_s)
    assert r.returncode == 0, r.stderr[-3000:] + r.stdout[-2000:]
    mcap = str(tmp_path / "run" / "run.mcap")
    fixes = [m for m in (rec.decode() for rec in iter_records(mcap, {"uuv/link/rx"})) if m.kind == "usbl_fix"]
    events = [rec.decode() for rec in iter_records(mcap, {"uuv/nav/coop/usbl_factors"})]
    return tmp_path / "run", fixes, events


def put_msg(session, key: str, msg, stamp_ns: int) -> None:
    """Publish a schema'd message from a raw session, as a node would (stamp, version, encoding, and
    blocking congestion control: a put's default drops a sample when the transmit queue is full, which
    a test's burst of puts on a loaded host can fill)."""
    import zenoh

    from coopnav import bus, schemas

    msg.header.stamp_ns = stamp_ns
    msg.header.version = schemas.versions().get(msg.DESCRIPTOR.full_name, 1)
    session.put(key, msg.SerializeToString(), encoding=bus.encoding_for(msg.DESCRIPTOR.full_name),
                congestion_control=zenoh.CongestionControl.BLOCK)


def wait_routes(session, *keys: str, timeout: float = 10.0) -> None:
    """Until a subscriber of each key is known to `session`, so that its puts on them are delivered (a fixed sleep
    for the routes to form is too short on a loaded host). Returns at the timeout regardless: the test's own
    checks then say what is missing."""
    import time

    publishers = [session.declare_publisher(k) for k in keys]
    try:
        deadline = time.monotonic() + timeout
        while not all(p.matching_status.matching for p in publishers) and time.monotonic() < deadline:
            time.sleep(0.01)
    finally:
        for p in publishers:
            p.undeclare()


# Under pytest-xdist (`-n 2 --dist loadgroup`, pyproject.toml's addopts) these modules' tests all run
# on one worker, one at a time, while every other test runs on the other: the whole-system tests
# (`coopnav up`, or a router with most services), since two lock-step systems at once on two cores
# would each get half the machine, and the tests that bound a process's wall time (pacing to a
# real-time factor, an exit within 2 s of SIGTERM, a scheduling change within 0.4 s).
SERIAL_MODULES = {
    "test_cutoff_e2e", "test_operator_e2e", "test_determinism_e2e", "test_feedback_e2e", "test_follower_seek_e2e", "test_mission_end_e2e", "test_nav_replay",
    "test_owtt_e2e", "test_platform_up", "test_restart_e2e", "test_sim_grid_crs", "test_sweep_e2e", "test_usbl_mounting_e2e",
    "test_system_coop", "test_usbl_scale_e2e", "test_sea_state_e2e",
    "test_link_service", "test_platform_recorder", "test_platform_shutdown", "test_platform_systemd",
    "test_sim_service", "test_upload_via_usv_e2e", "test_high_latency_link_e2e", "test_foxglove_live_e2e",
}


def pytest_collection_modifyitems(config, items):
    missing = SERIAL_MODULES - {p.stem for p in Path(__file__).parent.glob("test_*.py")}
    if missing:  # a renamed module would otherwise run beside a whole system unnoticed
        raise pytest.UsageError(f"tests/conftest.py SERIAL_MODULES names no such test module: {sorted(missing)}")
    for item in items:
        if item.module.__name__.rsplit(".", 1)[-1] in SERIAL_MODULES:
            item.add_marker(pytest.mark.xdist_group("serial"))
