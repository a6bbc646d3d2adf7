"""The supervisor's fork server (coopnav/forkserver.py): a node forked from it is this process's child, in its
own session, with the environment, arguments and log it was given; its exit code, signal and crash reach
NodeProcess as they would reach subprocess.Popen."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys

import pytest

from coopnav import forkserver, parent_watch
from tests.conftest import ROOT


@pytest.fixture
def server(tmp_path):
    env = dict(os.environ, SERVER_ONLY="1", PYTHONPATH=str(ROOT))
    fs = forkserver.ForkServer(tmp_path / "forkserver.log", env)
    assert fs.start()
    yield fs
    fs.close()


def probe(server, tmp_path, how: str, name: str = "probe"):
    # named as the supervisor names itself: the probe waits to be adopted before it looks at its parent (a full
    # suite here once saw the middle parent, not yet gone, under load)
    env = dict(os.environ, PROBE_ENV="given", PYTHONPATH=str(ROOT), **{parent_watch.ENV: str(os.getpid())})
    env.pop("SERVER_ONLY", None)
    argv = [sys.executable, "-m", "tests.support.forked_probe", str(tmp_path / f"{name}.json"), how]
    proc = server.spawn(argv, env, tmp_path / f"{name}.log")
    assert proc is not None
    return proc


def test_a_forked_node_is_our_child_in_its_own_session_with_its_env_args_and_log(server, tmp_path):
    proc = probe(server, tmp_path, "3")
    assert proc.wait(timeout=20) == 3 and proc.poll() == 3
    seen = json.loads((tmp_path / "probe.json").read_text())
    assert seen["pid"] == proc.pid and seen["ppid"] == os.getpid() and seen["sid"] == proc.pid
    assert seen["probe_env"] == "given" and seen["server_only"] is None  # the request's environment, not the server's
    assert seen["argv"][1:] == [str(tmp_path / "probe.json"), "3"] and seen["argv"][0].endswith("forked_probe.py")
    assert seen["main"] == "__main__" and seen["numpy_loaded"] and seen["cwd"] == os.getcwd()
    assert (tmp_path / "probe.log").read_text().splitlines() == ["probe stdout", "probe stderr"]


def test_a_crash_is_exit_code_1_with_its_traceback_in_the_log_and_a_signal_is_its_negative(server, tmp_path):
    crashed = probe(server, tmp_path, "raise", "crashed")
    sleeper = probe(server, tmp_path, "sleep", "sleeper")
    assert crashed.wait(timeout=20) == 1
    assert "RuntimeError: probe failed on purpose" in (tmp_path / "crashed.log").read_text()
    while not (tmp_path / "sleeper.json").exists():
        assert sleeper.poll() is None
    with pytest.raises(subprocess.TimeoutExpired):
        sleeper.wait(timeout=0.2)
    sleeper.send_signal(signal.SIGTERM)
    assert sleeper.wait(timeout=20) == -signal.SIGTERM
    sleeper.kill()  # gone already: nothing to signal, no error


def test_what_the_server_cannot_start_is_left_to_popen(server, tmp_path):
    assert server.spawn([sys.executable, "tests/support/forked_probe.py"], dict(os.environ), tmp_path / "x.log") is None
    server.close()
    assert server.spawn([sys.executable, "-m", "tests.support.forked_probe"], dict(os.environ), tmp_path / "y.log") is None


def test_the_environment_switch(monkeypatch):
    monkeypatch.setenv(forkserver.ENV, "0")
    assert not forkserver.enabled()
    monkeypatch.delenv(forkserver.ENV)
    assert forkserver.enabled() == sys.platform.startswith("linux")


def test_the_servers_inbox_reads_whole_requests_and_tells_when_one_waits():
    r, w = os.pipe()
    inbox = forkserver._Inbox(r)
    assert not inbox.waiting()
    frame = json.dumps({"module": "m", "args": ["a"]}).encode()
    os.write(w, forkserver._HEADER.pack(len(frame)) + frame[:5])
    assert inbox.waiting()  # something to read: the next request may take no import first
    os.write(w, frame[5:] + forkserver._HEADER.pack(len(frame)) + frame)
    assert inbox.next() == {"module": "m", "args": ["a"]}
    assert inbox.waiting() and inbox.next() == {"module": "m", "args": ["a"]}  # the second, already buffered
    os.close(w)
    assert inbox.waiting() and inbox.next() is None  # the end of the input
    os.close(r)
