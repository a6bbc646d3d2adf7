"""`coopnav up` end to end with real processes: router, recorder and a clock source."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from coopnav import mcaptools
from coopnav.proc_stats import context_switches
from coopnav.recording import iter_records, read_metadata
from tests.conftest import ROOT, free_port

SCENARIO = ROOT / "tests" / "scenarios" / "platform.toml"


def coopnav(*args: str, timeout: float = 120, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "coopnav.cli", *args], capture_output=True, text=True, timeout=timeout, cwd=ROOT,
        env={**os.environ, **(env or {})},
    )


def up_with_stubborn_recorder(tmp_path, launch: str, duration_s: float, env: dict[str, str] | None = None):
    """`coopnav up` on the platform scenario with tests/support/stubborn_recorder.py as the recorder
    (`launch`: extra launch settings, TOML lines); (out dir, completed process)."""
    out = tmp_path / "run"
    scenario = tmp_path / "stubborn.toml"
    scenario.write_text(SCENARIO.read_text().replace(
        "[nodes.recorder]\n",
        f'[nodes.recorder]\nservice = "tests.support.stubborn_recorder"\n{launch}\n'
        f'[nodes.recorder.config]\npath = "{out / "run.mcap"}"\n',
    ))
    r = coopnav("up", "--scenario", str(scenario), "--out", str(out), "--port", str(free_port()), "--quiet",
                "--no-analyze", "--duration", str(duration_s), env=env)
    return out, r


def test_up_records_the_run_and_exits_zero(tmp_path):
    out = tmp_path / "run"
    r = coopnav("up", "--scenario", str(SCENARIO), "--out", str(out), "--port", str(free_port()), "--quiet", "--no-analyze")
    assert r.returncode == 0, r.stderr + r.stdout
    info = mcaptools.info(out / "run.mcap")
    assert info.complete
    assert info.channels["sim/clock"][1] == 20 * 50  # every clock tick of 20 s at 50 Hz: nothing lost
    assert info.channels["uuv/sensors/depth"][1] == 100
    assert info.end_ns == 20_000_000_000  # log time is sim time
    meta = read_metadata(str(out / "run.mcap"))
    assert meta["scenario"]["name"] == "platform"
    assert "config/sim" in meta and "config/recorder" in meta
    events = [r.decode() for r in iter_records(str(out / "run.mcap"), {"sys/events"})]
    kinds = {(e.node, e.event) for e in events}
    # the recorder's own "start" precedes its subscription; from "ready" on everything is recorded, up to
    # the stop of every node stopped before it (it drains what is on its way before it finishes)
    assert {("recorder", "ready"), ("sim", "start"), ("sim", "ready"), ("sim", "stop")} <= kinds
    assert [e.event for e in events if e.node == "sim"][-1] == "stop"
    for log in ("router", "recorder", "sim"):
        assert (out / "logs" / f"{log}.log").exists()
    cpu = json.loads((out / "cpu.json").read_text())
    # counted from the clock's start, which this ticker can nearly finish before the snapshot
    assert set(cpu["switches_run"]) == {"router", "recorder", "sim", "forkserver"}  # forkserver: the nodes' imports
    assert all(v >= 0 and i >= 0 for v, i in cpu["switches_run"].values())


def test_context_switches_count_every_thread_of_a_process_and_none_once_it_is_gone():
    before = context_switches(os.getpid())
    napped, done = threading.Event(), threading.Event()

    def nap():
        for _ in range(50):
            time.sleep(0.001)  # each sleep blocks the thread: a voluntary switch
        napped.set()
        done.wait()  # stay alive (a thread that ended is no longer listed) until counted

    t = threading.Thread(target=nap)
    t.start()
    napped.wait()
    during = context_switches(os.getpid())
    done.set()
    t.join()
    assert during[0] - before[0] >= 50
    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    assert context_switches(gone.pid) is None


def test_crashed_node_is_restarted_and_the_event_recorded(tmp_path):
    out = tmp_path / "run"
    marker = tmp_path / "crashed-once"
    r = coopnav(
        "up", "--scenario", str(SCENARIO), "--out", str(out), "--port", str(free_port()), "--quiet", "--no-analyze",
        "--duration", "8", "--set", "sim.crash_at_s=3", "--set", f"sim.crash_marker={marker}",
    )
    assert r.returncode == 0, r.stderr + r.stdout
    assert marker.exists()
    events = [(e.node, e.event, e.exit_code) for e in (x.decode() for x in iter_records(str(out / "run.mcap"), {"sys/events"}))]
    assert ("sim", "crash", 3) in events
    assert ("sim", "restart", 0) in events


def flaky_scenario(tmp_path, *nodes: str) -> Path:
    """The platform scenario plus tests/support/flaky_start nodes ("flaky_start-<instance>", then the TOML lines
    of its table)."""
    text = SCENARIO.read_text()
    for node in nodes:
        name, _, extra = node.partition("\n")
        text += (f'\n[nodes.{name}]\nservice = "tests.support.flaky_start"\ninstance = "{name.split("-")[1]}"\n'
                 f'restart_sec = 0.2\n{extra}\n')
    scenario = tmp_path / "flaky.toml"
    scenario.write_text(text)
    return scenario


def test_nodes_start_together_and_one_that_dies_while_starting_is_restarted(tmp_path):
    """Nodes whose `after` nodes are ready start at once (as systemd's After=); one that exits before
    it is ready is started again under its restart policy while the others go on starting."""
    scenario = flaky_scenario(
        tmp_path,
        f'flaky_start-a\n[nodes.flaky_start-a.config]\ncrash_marker = "{tmp_path / "a"}"',
        f'flaky_start-b\n[nodes.flaky_start-b.config]\ncrash_marker = "{tmp_path / "b"}"',
    )
    out = tmp_path / "run"
    r = coopnav("up", "--scenario", str(scenario), "--out", str(out), "--port", str(free_port()), "--quiet",
                "--no-analyze", "--duration", "3")
    assert r.returncode == 0, r.stderr + r.stdout
    assert (tmp_path / "a").exists() and (tmp_path / "b").exists()
    events = [(e.node, e.event, e.exit_code) for e in (x.decode() for x in iter_records(str(out / "run.mcap"), {"sys/events"}))]
    for name in ("flaky_start-a", "flaky_start-b"):
        mine = [(kind, code) for node, kind, code in events if node == name]
        assert mine[:5] == [("start", 0), ("crash", 3), ("restart", 0), ("start", 0), ("ready", 0)], mine
    order = [(node, kind) for node, kind, _ in events]
    # one wave: both were started before either was ready, and the clock source only after both
    assert order.index(("flaky_start-b", "start")) < order.index(("flaky_start-a", "crash"))
    assert order.index(("flaky_start-a", "start")) < order.index(("flaky_start-b", "crash"))
    assert max(order.index(("flaky_start-a", "ready")), order.index(("flaky_start-b", "ready"))) < order.index(("sim", "start"))


def test_a_node_that_dies_while_starting_with_restart_no_fails_the_run_in_one_line(tmp_path):
    scenario = flaky_scenario(tmp_path, 'flaky_start-a\nrestart = "no"\n[nodes.flaky_start-a.config]\nalways = true', "flaky_start-b")
    out = tmp_path / "run"
    r = coopnav("up", "--scenario", str(scenario), "--out", str(out), "--port", str(free_port()), "--quiet",
                "--no-analyze", "--duration", "3")
    assert r.returncode == 1, r.stderr + r.stdout
    line = r.stderr.strip().splitlines()[-1]
    assert "flaky_start-a exited with code 3 before it was ready (see logs/flaky_start-a.log)" in line, r.stderr
    assert mcaptools.finished(out / "run.mcap")  # what started was stopped in order: the recording is whole


def test_a_node_that_exits_with_a_bad_config_is_not_restarted_and_the_run_fails_with_its_line(tmp_path):
    """Exit code 2 (EXIT_CONFIG) says the node's config is bad: a restart would say it again, so the run fails
    at once with the line the node printed (as systemd's RestartPreventExitStatus=2 in the units)."""
    scenario = flaky_scenario(tmp_path, 'flaky_start-a\n[nodes.flaky_start-a.config]\nalways = true\nexit_code = 2\n'
                                        'last_words = "config error: flaky_start-a.port: 1 is not ours"')
    out = tmp_path / "run"
    r = coopnav("up", "--scenario", str(scenario), "--out", str(out), "--port", str(free_port()), "--quiet",
                "--no-analyze", "--duration", "3")
    assert r.returncode == 1, r.stderr + r.stdout
    line = r.stderr.strip().splitlines()[-1]
    assert ("flaky_start-a: config error: flaky_start-a.port: 1 is not ours (not restarted; see "
            "logs/flaky_start-a.log)") in line, r.stderr
    events = [(e.node, e.event, e.exit_code) for e in (x.decode() for x in iter_records(str(out / "run.mcap"), {"sys/events"}))]
    mine = [(kind, code) for node, kind, code in events if node == "flaky_start-a"]
    assert mine == [("start", 0), ("crash", 2), ("give_up", 2)], mine


def test_a_recorder_killed_before_it_finished_fails_the_run_and_its_records_are_recovered(tmp_path):
    """A recorder that does not stop on SIGTERM is killed after its stop timeout: `coopnav up` says so
    in one line and exits 1, run.mcap holds what it had flushed (finished, readable), and the
    unfinished file is kept beside it."""
    out, r = up_with_stubborn_recorder(tmp_path, "stop_timeout_s = 1.0", 6)
    assert r.returncode == 1, r.stderr + r.stdout
    line = r.stderr.strip().splitlines()[-1]
    assert "recorder exited with code -9 without finishing" in line and "messages recovered" in line, r.stderr
    assert (out / "run.mcap.1.partial").exists()
    info = mcaptools.info(out / "run.mcap")
    assert info.complete and mcaptools.finished(out / "run.mcap")
    assert not mcaptools.finished(out / "run.mcap.1.partial")
    clock = info.channels["sim/clock"][1]
    assert clock >= 4 * 50  # flushed every 1 s of sim time: at most the last second is lost
    assert clock == sum(1 for _ in iter_records(str(out / "run.mcap"), {"sim/clock"}))


def test_a_recorder_that_crashed_for_good_has_its_records_recovered_too(tmp_path):
    """restart = "no": the crash fails the run (or, if the run completes before the launcher sees the
    crash, the unfinished recording does), and the unfinished file is recovered either way."""
    out, r = up_with_stubborn_recorder(tmp_path, 'restart = "no"', 8, env={"STUBBORN_RECORDER_CRASH_AT_S": "3"})
    assert r.returncode == 1, r.stderr + r.stdout
    last = r.stderr.strip().splitlines()[-1]  # the crash, or (seen after the short run completed) the recording
    assert "recorder failed with exit code 3" in last or "recorder exited with code 3 without finishing" in last, last
    assert "recorder exited with code 3 without finishing" in r.stderr and "messages recovered" in r.stderr
    info = mcaptools.info(out / "run.mcap")
    assert info.complete and info.channels["sim/clock"][1] >= 50  # flushed each 1 s of sim time before the crash


def test_invalid_scenario_exits_nonzero_with_one_line_and_starts_nothing(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(SCENARIO.read_text().replace("[nodes.recorder]", "[nodes.recorder]\n[nodes.recorder.config]\nflush_every = -4"))
    out = tmp_path / "run"
    r = coopnav("up", "--scenario", str(bad), "--out", str(out), "--port", str(free_port()), "--quiet")
    assert r.returncode == 2
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, r.stderr
    assert str(bad) in lines[0] and "nodes.recorder.config.flush_every" in lines[0]
    assert not (out / "logs").exists()  # nothing was started


def test_unknown_key_and_bad_toml_are_reported(tmp_path):
    bad = tmp_path / "typo.toml"
    bad.write_text(SCENARIO.read_text().replace("duration_s = 20", "duraton_s = 20"))
    r = coopnav("up", "--scenario", str(bad), "--out", str(tmp_path / "o"), "--quiet")
    assert r.returncode == 2 and "scenario.duraton_s" in r.stderr
    broken = tmp_path / "broken.toml"
    broken.write_text("[scenario\nname=")
    r = coopnav("up", "--scenario", str(broken), "--out", str(tmp_path / "o"), "--quiet")
    assert r.returncode == 2 and "not valid TOML" in r.stderr
    r = coopnav("up", "--scenario", str(SCENARIO), "--out", str(tmp_path / "o"), "--quiet", "--set", "recorder.bogus=1")
    assert r.returncode == 2  # the file is fine: the line says the overrides are in play
    assert r.stderr.strip() == f"error: config: {SCENARIO} (with overrides): nodes.recorder.config.bogus: Extra inputs are not permitted"
    assert not Path(tmp_path / "o" / "logs").exists()


def test_the_navigation_the_autopilot_steers_by_must_publish_a_pose_every_control_period():
    from coopnav.config import ConfigError, load_scenario
    from coopnav.launch import validate

    sc = load_scenario("paper-high")
    assert sc.nodes["uuv_nav-coop"].config["pose_rate_hz"] == 5.0  # fine while the autopilot takes the INS
    validate(sc)
    sc.nodes["uuv_autopilot"].config["nav_source"] = "uuv/nav/coop/pose"
    # coop merges the fixes up to the link's horizon (ordered_inputs = "all"): on the command path that waits
    # for a tick the simulator steps to only after the command (measured: 10 s of wall time per 1 s of sim time)
    with pytest.raises(ConfigError, match=r'nodes.uuv_nav-coop.config.ordered_inputs = "all": uuv_autopilot steers by'):
        validate(sc)
    sc.nodes["uuv_nav-coop"].config["ordered_inputs"] = "delayed_link"
    with pytest.raises(ConfigError, match=r"nodes.uuv_nav-coop.config.pose_rate_hz = 5: uuv_autopilot steers by"):
        validate(sc)
    sc.nodes["uuv_nav-coop"].config["pose_rate_hz"] = 0.0
    validate(sc)
    sc.nodes["uuv_autopilot"].config["nav_source"] = "uuv/nav/ins/pose"
    sc.nodes["uuv_nav-ins"].config["ordered_inputs"] = "sensors"  # waits for the 1 Hz GNSS at the surface
    with pytest.raises(ConfigError, match=r'nodes.uuv_nav-ins.config.ordered_inputs = "sensors"'):
        validate(sc)


def test_the_link_and_the_simulators_usbl_must_not_cross_two_different_waters():
    from coopnav.config import ConfigError, load_scenario
    from coopnav.launch import validate

    sc = load_scenario("paper-high")
    cast = [[0.0, 1525.0], [60.0, 1495.0]]
    sc.nodes["acoustic_link"].config["sound_speed_profile"] = cast
    validate(sc)  # the link's profile alone: the USBL keeps its constant speed
    sc.nodes["sim"].config.setdefault("sensors", {})["usbl_sound_speed_profile"] = [[0.0, 1525.0], [60.0, 1495.0]]
    validate(sc)
    sc.nodes["sim"].config["sensors"]["usbl_sound_speed_profile"] = [[0.0, 1525.0], [60.0, 1490.0]]
    with pytest.raises(ConfigError, match="usbl_sound_speed_profile differs from nodes.acoustic_link"):
        validate(sc)


def test_fixes_with_their_line_of_sight_need_a_link_that_takes_36_bytes():
    from coopnav.config import ConfigError, load_scenario
    from coopnav.launch import validate

    sc = load_scenario("paper-high")
    sc.nodes["usv_usbl"].config["send_line_of_sight"] = True
    validate(sc)  # ideal: 1024 B frames
    sc.nodes["acoustic_link"].config["profile"] = "typical"
    validate(sc)  # 64 B
    sc.nodes["acoustic_link"].config["profile"] = "harsh"
    with pytest.raises(ConfigError, match="send_line_of_sight = true makes 36-byte fixes.*harsh.*= 32"):
        validate(sc)
    sc.nodes["usv_usbl"].config["send_over_link"] = False
    validate(sc)  # nothing crosses the link
    sc.nodes["usv_usbl"].config["send_line_of_sight"] = False
    sc.nodes["uuv_nav-coop"].config.setdefault("graph", {})["usbl_range_scale"] = True
    with pytest.raises(ConfigError, match="uuv_nav-coop.config.graph.usbl_range_scale = true needs .*send_line_of_sight"):
        validate(sc)
    sc.nodes["usv_usbl"].config["send_line_of_sight"] = True
    validate(sc)


def test_fixes_with_the_transceiver_attitude_need_a_link_that_takes_42_bytes():
    from coopnav.config import ConfigError, load_scenario
    from coopnav.launch import validate

    sc = load_scenario("paper-high")
    sc.nodes["uuv_nav-coop"].config.setdefault("graph", {})["usbl_mounting_error"] = True
    with pytest.raises(ConfigError, match="usbl_mounting_error = true needs .*send_transceiver_attitude = true"):
        validate(sc)
    sc.nodes["usv_usbl"].config["send_line_of_sight"] = True  # the line of sight alone is not enough
    with pytest.raises(ConfigError, match="send_transceiver_attitude"):
        validate(sc)
    sc.nodes["usv_usbl"].config["send_transceiver_attitude"] = True
    sc.nodes["acoustic_link"].config["profile"] = "typical"
    validate(sc)  # 64 B frames
    sc.nodes["acoustic_link"].config["profile"] = "harsh"
    with pytest.raises(ConfigError, match="send_transceiver_attitude = true makes 42-byte fixes.*harsh.*= 32"):
        validate(sc)


def test_the_scenarios_water_is_the_link_and_the_usbl_default_and_a_node_may_name_its_own(tmp_path):
    from coopnav.config import ConfigError, build_config, load_scenario
    from coopnav.launch import validate
    from services.acoustic_link.config import AcousticLinkConfig
    from services.sim.config import SimConfig

    sc = load_scenario("paper-high")
    assert build_config(AcousticLinkConfig, sc, "acoustic_link").sound_speed_profile is None
    cast = [(0.0, 1525.0), (60.0, 1495.0)]
    sc.scenario.sound_speed_profile = cast
    assert build_config(AcousticLinkConfig, sc, "acoustic_link").sound_speed_profile == cast
    assert build_config(SimConfig, sc, "sim").sensors.usbl_sound_speed_profile == cast
    validate(sc)
    sc.nodes["acoustic_link"].config["sound_speed_profile"] = [[0.0, 1500.0]]  # its own: now two waters
    with pytest.raises(ConfigError, match="usbl_sound_speed_profile differs"):
        validate(sc)
    bad = tmp_path / "bad_water.toml"
    bad.write_text(SCENARIO.read_text().replace("[scenario]\n", "[scenario]\nsound_speed_profile = [[10.0, 1500.0], [5.0, 1490.0]]\n"))
    r = coopnav("up", "--scenario", str(bad), "--out", str(tmp_path / "run"), "--port", str(free_port()), "--quiet")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "sound_speed_profile" in r.stderr and "strictly increase" in r.stderr, r.stderr


def test_up_refuses_a_port_another_router_listens_on(tmp_path):
    """A second `coopnav up` on a busy --port used to join the first run's bus (its own router failed to bind)."""
    import socket

    port = free_port()
    with socket.socket() as other:
        other.bind(("127.0.0.1", port))
        other.listen()
        r = coopnav("up", "--scenario", str(SCENARIO), "--out", str(tmp_path / "run"), "--port", str(port), "--quiet",
                    "--no-analyze")  # fmt: skip
    assert r.returncode == 1
    errors = [ln for ln in r.stderr.splitlines() if ln.startswith("error")]
    assert len(errors) == 1 and f"port {port} on 127.0.0.1 is in use" in errors[0] and "--port" in errors[0]
    assert not (tmp_path / "run" / "run.mcap").exists()


def test_a_run_whose_sim_time_stands_still_fails_naming_the_node_the_lock_step_waits_for(tmp_path):
    """A lock-step node that stops reporting progress (here it hangs at 2 s of sim time; a lost input
    route looks the same) holds the clock for good: the run fails after scenario.stall_timeout_s of
    wall time, in one line naming the node, instead of waiting for ever."""
    scenario = tmp_path / "stall.toml"
    scenario.write_text(SCENARIO.read_text() + (
        '\n[nodes.stalling_node]\nservice = "tests.support.stalling_node"\nafter = ["recorder"]\n'
        '[nodes.sim.config]\nstall_warn_s = 0.5\nwait_for = ["stalling_node"]\n'
    ))
    out = tmp_path / "run"
    t0 = time.monotonic()
    r = coopnav("up", "--scenario", str(scenario), "--out", str(out), "--port", str(free_port()), "--quiet",
                "--no-analyze", "--set", "scenario.stall_timeout_s=3")
    assert r.returncode == 1, r.stderr + r.stdout
    line = r.stderr.strip().splitlines()[-1]
    assert "sim time has not advanced past 2." in line and "stalling_node" in line, r.stderr
    assert "logs/stalling_node.log" in line and (out / "logs" / "stalling_node.log").exists()
    assert time.monotonic() - t0 < 60  # not the 20 s scenario's worth of waiting, nor a hang
    assert mcaptools.finished(out / "run.mcap")  # everything stopped in order: the recording is whole


def test_a_node_that_leaves_the_bus_while_its_process_runs_is_reported_lost_and_rejoined(tmp_path):
    """A node frozen for 5 s loses its session's lease and its liveliness token: the lock-step stops
    waiting for it and the run goes on without its outputs. The supervisor says so (a "lost" event,
    recorded, and a warning), and says again when the node is back on the bus."""
    scenario = tmp_path / "pause.toml"
    scenario.write_text(SCENARIO.read_text().replace("duration_s = 20", "duration_s = 30") + (
        '\n[nodes.pausing_node]\nservice = "tests.support.pausing_node"\nafter = ["recorder"]\n'
        '[nodes.sim.config]\nstep_sleep_s = 0.01\n'  # 30 s of sim time in ~15 s of wall
    ))
    out = tmp_path / "run"
    r = coopnav("up", "--scenario", str(scenario), "--out", str(out), "--port", str(free_port()), "--quiet",
                "--no-analyze")
    assert r.returncode == 0, r.stderr + r.stdout
    events = [(e.node, e.event, e.header.stamp_ns) for e in (x.decode() for x in iter_records(str(out / "run.mcap"),
                                                                                             {"sys/events"}))]
    mine = [(kind, t) for node, kind, t in events if node == "pausing_node"]
    kinds = [k for k, _ in mine]
    # its stop is recorded too: the recorder, stopped right after it, takes what is on its way first
    assert kinds.index("ready") < kinds.index("lost") < kinds.index("rejoined") < kinds.index("stop"), mine
    t_lost = dict(mine)["lost"]
    assert 2e9 < t_lost < 2e9 + 2 * 6e9  # after the pause began, within its 5 s of wall (~2x real time)
    assert "pausing_node left the bus while its process runs" in r.stderr
    assert kinds.count("lost") == 1 and "crash" not in kinds  # once, and the process was never restarted
    # Back on the bus, it was waited for again (and not where it had left, for input that would not come):
    # its reports go on to the end of the run.
    processed = [x.decode().processed_ns for x in iter_records(str(out / "run.mcap"), {"sys/status/pausing_node"})]
    assert max(processed) >= 29e9


def test_a_set_naming_a_service_applies_to_each_of_its_instances():
    from coopnav.config import ConfigError, load_scenario
    from coopnav.run_overrides import apply_run_overrides

    sc = apply_run_overrides(load_scenario("paper-high"), sets=["uuv_nav.ekf.water_track=true",
                                                               "uuv_nav-coop.pose_rate_hz=0"])
    navs = {nid: n.config for nid, n in sc.nodes.items() if nid.startswith("uuv_nav-")}
    assert sorted(navs) == ["uuv_nav-coop", "uuv_nav-ins", "uuv_nav-terrain"]
    assert all(c["ekf"]["water_track"] is True for c in navs.values())
    assert navs["uuv_nav-coop"]["pose_rate_hz"] == 0 and navs["uuv_nav-terrain"]["pose_rate_hz"] == 5.0
    assert "water_track" not in sc.nodes["sim"].config.get("ekf", {})
    with pytest.raises(ConfigError, match="no node or service 'uuv_navx'"):
        apply_run_overrides(load_scenario("paper-high"), sets=["uuv_navx.ekf.water_track=true"])


def test_a_set_into_nodes_reaches_launch_keys_and_makes_the_feedback_scenario():
    from coopnav.config import ConfigError, load_scenario
    from coopnav.run_overrides import apply_run_overrides

    sets = ['nodes.uuv_nav-coop.cpu_class="normal"', "nodes.uuv_nav-coop.config.pose_rate_hz=0",
            'uuv_nav-coop.ordered_inputs="delayed_link"', "uuv_nav-coop.link_delay_s=1.0",
            'nodes.uuv_autopilot.after=["uuv_nav-coop"]', 'uuv_autopilot.nav_source="uuv/nav/coop/pose"']
    sc = apply_run_overrides(load_scenario("paper-low"), sets=sets)
    feedback = load_scenario("paper-low-feedback")
    for nid in ("uuv_nav-coop", "uuv_autopilot", "uuv_nav-ins", "sim"):
        assert sc.nodes[nid] == feedback.nodes[nid], nid
    every = apply_run_overrides(load_scenario("paper-low"), sets=["nodes.uuv_nav.restart_sec=2"])
    assert {n.restart_sec for nid, n in every.nodes.items() if nid.startswith("uuv_nav-")} == {2.0}
    with pytest.raises(ConfigError, match="nodes.NODE.KEY=VALUE"):
        apply_run_overrides(load_scenario("paper-low"), sets=["nodes.sim=3"])
    with pytest.raises(ConfigError) as bad:
        apply_run_overrides(load_scenario("paper-low"), sets=['nodes.sim.cpu_class="fast"'])
    assert "cpu_class" in str(bad.value) and "\n" not in str(bad.value)


def run_processes(port: int) -> list[int]:
    """The processes whose command line names this run's router (the router, the nodes)."""
    from coopnav.forkserver import command_line

    found = []
    for d in os.listdir("/proc"):
        try:
            if f"tcp/127.0.0.1:{port}" in " ".join(command_line(int(d))) and int(d) != os.getpid():
                found.append(int(d))
        except (OSError, ValueError):
            continue
    return found


def test_a_supervisor_killed_with_sigkill_takes_its_processes_with_it_and_the_recording_is_finished(tmp_path):
    """Every node runs in a session of its own, so nothing but coopnav/parent_watch.py ends them when the
    supervisor cannot (SIGKILL): each stops as on SIGTERM, the recorder finishing its file."""
    scenario = tmp_path / "long.toml"
    scenario.write_text(SCENARIO.read_text().replace("duration_s = 20", "duration_s = 120") + (
        '\n[nodes.sim.config]\nstep_sleep_s = 0.01\n'  # 120 s of sim time in ~60 s of wall: killed long before
    ))
    out, port = tmp_path / "run", free_port()
    up = subprocess.Popen([sys.executable, "-m", "coopnav.cli", "up", "--scenario", str(scenario), "--out", str(out),
                           "--port", str(port), "--quiet", "--no-analyze"], cwd=ROOT, stdout=subprocess.DEVNULL,
                          stderr=subprocess.DEVNULL)  # fmt: skip
    try:
        deadline = time.monotonic() + 60
        while len(run_processes(port)) < 3 and time.monotonic() < deadline:  # router, recorder, clock
            time.sleep(0.2)
        started = run_processes(port)
        assert len(started) >= 3, started
        time.sleep(3.0)  # recording
        up.kill()
        up.wait()
        deadline = time.monotonic() + 20
        while run_processes(port) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert run_processes(port) == []
    finally:
        for pid in run_processes(port):
            os.kill(pid, 9)
    assert mcaptools.finished(out / "run.mcap")
    assert "wrote" in (out / "logs" / "recorder.log").read_text()  # its stop's last line: stopped, not killed
