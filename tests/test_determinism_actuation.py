"""The simulator's actuation rule (services/sim/actuation.py): thrust depends on data times only."""

from services.sim.actuation import CommandSchedule, DataHorizon
from services.sim.config import SimConfig, TerrainConfig
from services.sim.core import SimCore

MS = 1_000_000
S = 1_000_000_000


def test_schedule_arms_at_a_fixed_time_and_waits_for_the_first_command_from_then_on():
    s = CommandSchedule(startup_s=2.0, arm_at_s=3.0)
    assert s.armed and not s.heard
    assert not s.must_wait(2999 * MS)  # before arm_at nothing acts: nothing to wait for
    assert s.must_wait(3000 * MS)  # from arm_at on the first command is waited for, never assumed
    s.offer(1060 * MS, 1100 * MS, [0.1])  # the first command, sampled at 1.06 s, arriving whenever
    assert s.armed_from == 3000 * MS and s.early == 1 and s.heard  # not 1.06 + 2 s: arrival-independent
    for k in range(11, 32):
        s.offer(k * 100 * MS, (k + 1) * 100 * MS, [k / 100])
    assert s.early == 20 and s.select(3050 * MS) == (3000 * MS, [0.3])
    s.disarm()  # the commander went away; back later it is re-armed by the relative rule
    s.offer(5000 * MS, 5100 * MS, [0.5])
    assert s.armed_from == 7000 * MS


def test_schedule_arms_after_startup_and_picks_the_latest_command_at_the_horizon():
    s = CommandSchedule(startup_s=1.0)
    assert not s.armed and not s.must_wait(5 * S)  # no commander heard yet: nothing to wait for
    s.offer(1000 * MS, 1100 * MS, [0.1])  # first command arms at 1.0 + 1.0 s
    assert s.armed_from == 2000 * MS and s.early == 1
    for k in range(11, 25):
        s.offer(k * 100 * MS, (k + 1) * 100 * MS, [k / 100])
    assert s.early == 10  # 1.1 .. 1.9 s sampled before arming: dropped
    assert s.select(1950 * MS) is None  # nothing armed at or before the horizon
    assert s.select(2250 * MS) == (2200 * MS, [0.22])  # latest <= H; 2.0 and 2.1 superseded
    assert s.select(2250 * MS) is None  # already applied


def test_schedule_finality_follows_the_promise_and_rejects_out_of_order_commands():
    s = CommandSchedule(startup_s=0.0)
    s.offer(1000 * MS, 1100 * MS, [0.0])
    assert not s.must_wait(1000 * MS)  # the command at the horizon itself is in
    assert not s.must_wait(1099 * MS)  # the promise: nothing before 1.1 s can still come
    assert s.must_wait(1100 * MS)  # the 1.1 s command is due and missing
    s.offer(900 * MS, 1000 * MS, [0.5])  # older than the newest: dropped and counted
    assert s.out_of_order == 1 and s.must_wait(1100 * MS)
    s.offer(1100 * MS, 1200 * MS, None)  # rejected setpoints still prove progress
    assert not s.must_wait(1150 * MS)
    assert s.select(1150 * MS) == (1000 * MS, [0.0])


def test_late_command_is_counted_and_a_stalled_or_departed_commander_is_not_waited_for():
    s = CommandSchedule(startup_s=0.0)
    s.offer(1000 * MS, 1100 * MS, [0.1])
    s.select(1300 * MS)  # the step at H = 1.3 s ran without the 1.1-1.3 s commands
    s.offer(1100 * MS, 1200 * MS, [0.2])
    assert s.late == 1
    s.stalled = True  # the shell's wall-clock bound expired
    assert not s.must_wait(1500 * MS)
    s.offer(1200 * MS, 1300 * MS, [0.3])  # a new command: waiting resumes
    assert s.must_wait(1500 * MS)
    s.disarm()  # liveliness lost
    assert not s.armed and not s.must_wait(1500 * MS)
    s.offer(5000 * MS, 5100 * MS, [0.4])  # back: re-armed from its new first command
    assert s.armed_from == 5000 * MS


def test_data_horizon_waits_for_every_stream_and_for_gnss_only_while_valid():
    h = DataHorizon(["uuv/sensors/ahrs", "uuv/sensors/dvl", "uuv/sensors/gnss"])
    h.observe("uuv/sensors/ahrs", 0)
    h.observe("uuv/sensors/dvl", 0)
    assert h.value(0) is None  # GNSS has not spoken: no command can be computed yet
    h.observe("uuv/sensors/gnss", 1000 * MS, valid=True)
    h.observe("uuv/sensors/ahrs", 1060 * MS)
    h.observe("uuv/sensors/dvl", 1200 * MS)
    assert h.value(1200 * MS) == 1000 * MS  # surfaced: the 1 Hz GNSS holds the horizon back
    h.observe("uuv/sensors/gnss", 2000 * MS, valid=False)
    h.observe("uuv/sensors/ahrs", 2000 * MS)
    h.observe("uuv/sensors/dvl", 2000 * MS)
    h.observe("uuv/sensors/ahrs", 2060 * MS)
    assert h.value(2060 * MS) == 2000 * MS  # submerged: GNSS not waited for; DVL at 2.0 s
    h.observe("other/key", 9 * S)
    assert DataHorizon([]).value(7) == 7


def core_with(**cfg) -> SimCore:
    terrain = TerrainConfig(source="flat", size_m=200, cell_m=4, flat_depth_m=40, origin_north_m=-100,
                            origin_east_m=-100)  # fmt: skip
    cfg.setdefault("command_arm_s", 0.0)  # the relative arming rule unless a test asks for arm_at
    return SimCore(SimConfig(terrain=terrain, **cfg), seed=3, sensor_profile="high-cost")


def commands_for(seconds: float) -> list[tuple[int, int, list[float]]]:
    """A commander's 10 Hz stream: (sample_ns, next_sample_ns, UUV setpoints) varying every command."""
    out = []
    for k in range(int(seconds * 10)):
        sp = [0.3 + 0.2 * ((k * 7) % 5) / 4, 0.3 + 0.2 * ((k * 3) % 5) / 4, 0.1 * (k % 3)]
        out.append((k * 100 * MS, (k + 1) * 100 * MS, sp))
    return out


def run(arrival, seconds: float = 4.0, shell_waits: bool = False, **cfg) -> tuple[list[bytes], SimCore]:
    """Step a core; arrival(k, T) -> how many of the queued commands have arrived before step k.

    shell_waits: like the shell, do not step while a due command can still arrive (here it
    arrives during the wait).
    """
    cfg.setdefault("command_startup_s", 0.0)
    core = core_with(**cfg)
    cmds, sent, truth = commands_for(seconds), 0, []
    try:
        for k in range(int(seconds * 50)):
            upto = min(len(cmds), arrival(k, core.now_ns))
            while sent < len(cmds) and (sent < upto or (shell_waits and core.must_wait("uuv"))):
                core.command("uuv", cmds[sent][2], cmds[sent][0], cmds[sent][1])
                sent += 1
            truth += [o.msg.SerializeToString() for o in core.step() if o.key == "sim/truth/uuv"]
    finally:
        core.close()
    return truth, core


def just_in_time(k: int, now_ns: int) -> int:
    """Commands arrive the moment the rule needs them: sample <= T - delay (the shell waits for that)."""
    return (now_ns - 100 * MS) // (100 * MS) + 1 if now_ns >= 100 * MS else 0


def test_thrust_depends_on_sample_times_not_on_arrival_times():
    no_inputs = {"command_inputs": {"uuv": [], "usv": []}}
    early, _ = run(lambda k, t: 10**6, **no_inputs)  # everything queued before the first step
    jit, core = run(just_in_time, **no_inputs)
    jittery, _ = run(lambda k, t: just_in_time(k, t) + (k * 7919) % 4, **no_inputs)  # 0..3 commands early
    assert early == jit == jittery
    assert core.schedules["uuv"].late == 0
    late, core = run(lambda k, t: max(0, just_in_time(k, t) - 2), **no_inputs)  # two commands behind
    assert late != early and core.schedules["uuv"].late > 0  # the rule is what makes them equal


def test_a_first_command_arriving_seconds_late_changes_nothing_with_arm_at():
    """The CI flake: the first command reached the simulator after first sample + startup_s."""
    no_inputs = {"command_inputs": {"uuv": [], "usv": []}}

    def slow_start(k, now_ns):  # the commander's pipeline holds its first commands until 3.4 s
        return just_in_time(k, now_ns) if now_ns >= 3400 * MS else 0

    def run_both(**cfg):
        early, _ = run(lambda k, t: 10**6, seconds=5.0, shell_waits=True, **no_inputs, **cfg)
        slow, core = run(slow_start, seconds=5.0, shell_waits=True, **no_inputs, **cfg)
        return early, slow, core.schedules["uuv"]

    early, slow, schedule = run_both(command_arm_s=3.0)
    assert early == slow and schedule.late == 0 and schedule.armed_from == 3000 * MS
    early, slow, schedule = run_both(command_arm_s=0.0, command_startup_s=2.0)  # the old rule
    assert early != slow and schedule.late > 0 and schedule.armed_from == 2000 * MS


def test_an_unstamped_commander_is_not_waited_for_at_arm_at():
    core = core_with(command_arm_s=0.5, command_inputs={"uuv": [], "usv": []})
    try:
        for _ in range(40):
            core.step()
        assert core.must_wait("uuv")  # past arm_at, nothing heard: a stamped commander would be awaited
        core.command("uuv", [0.4, 0.4, 0.0])  # hand-driven, unstamped: acts from the next step
        assert not core.must_wait("uuv")
        core.step()
        assert core.gates["uuv"].setpoints == [0.4, 0.4, 0.0]
    finally:
        core.close()


def test_command_waits_for_the_commanders_data_horizon_when_surfaced():
    core = core_with(command_startup_s=0.0)
    try:
        for _ in range(60):  # to 1.2 s: the surfaced UUV's GNSS (1 Hz, valid) spoke once, at 1.0 s
            core.step()
        assert core.horizon("uuv") == 1000 * MS  # not T - delay = 1.1 s: no command past 1.0 s computable
        core.command("uuv", [0.5, 0.5, 0.0], 1100 * MS, 1200 * MS)
        assert not core.must_wait("uuv")  # nothing more can act before the next fix
        for _ in range(40):
            core.step()
        assert core.gates["uuv"].setpoints == [0.0, 0.0, 0.0]  # 1.1 s command held back until GNSS 2.0 s
        assert core.horizon("uuv") == 1900 * MS and core.must_wait("uuv")  # the 1.2 s promise is due
        core.step()
        assert core.gates["uuv"].setpoints == [0.5, 0.5, 0.0]
    finally:
        core.close()
