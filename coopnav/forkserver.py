"""A fork server for the supervisor's node processes: the common imports paid once per run.

Every node is its own Python process, and each one used to import numpy, scipy's LAPACK, pydantic,
protobuf and our schemas, zenoh and pymavlink before doing anything of its own: ~0.8 CPU s a
process, ~9 of the ~15 CPU s `coopnav up` spends starting paper-high's eleven nodes on two cores.
The server imports them once (no thread of ours and none of zenoh's runs after these imports:
zenoh starts its runtime when a session opens), and, while no request waits, the navigation's and the
simulator's own cores (gtsam, kiss-icp, pybullet: ~1 CPU s each of four processes). It forks a
process per node, which runs its `python -m services.<name> ...` module in its own session (as
Popen's start_new_session), its output appended to its log, with the supervisor's environment for it
and that command line as its process title (ps, /proc/<pid>/cmdline).

The node is forked twice and its middle parent exits at once, so it is re-parented to the
supervisor, which marks itself a child subreaper (prctl PR_SET_CHILD_SUBREAPER) and so waits for
its nodes' exits as for its own children (`NodeProcess`, the Popen calls the supervisor uses).
Under systemd every node is its own unit and this is not used. COOPNAV_FORK_SERVER=0 turns it off
(every node started by Popen, as before); if the server cannot start or answer, the supervisor
falls back to Popen for that node and says so in its log.
"""

from __future__ import annotations

import ctypes
import json
import os
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

ENV = "COOPNAV_FORK_SERVER"
PRELOAD = ("numpy", "scipy.linalg", "pydantic", "google.protobuf", "zenoh", "coopnav.node", "coopnav.service_main", "coopnav.config",
           "coopnav.schemas", "coopnav.mavlink", "coopnav.acoustic", "coopnav.geoframe")  # fmt: skip
# Imported only while no request waits, one at a time (a request waits at most for one of them, ~0.3 s): the
# navigation's and the simulator's estimation and physics, for the processes that start after the first ones.
# No thread after these either (checked); one that fails to import is left to its node, which reports it.
WHEN_IDLE = ("gtsam", "scipy.spatial", "kiss_icp.pipeline", "services.uuv_nav.core", "pybullet", "services.sim.core")
PR_SET_CHILD_SUBREAPER = 36
_HEADER = struct.Struct("<I")


def enabled() -> bool:
    return os.environ.get(ENV, "1") != "0" and sys.platform.startswith("linux")


def set_subreaper(on: bool) -> bool:
    """Orphaned descendants (the forked nodes) become this process's children: True if the kernel agreed."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(PR_SET_CHILD_SUBREAPER, 1 if on else 0, 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _send(stream, obj) -> None:
    data = json.dumps(obj).encode()
    stream.write(_HEADER.pack(len(data)) + data)
    stream.flush()


def command_line(pid: int) -> list[str]:
    """A process's command line from /proc, in words: a forked node's is its title, one string with spaces."""
    return Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace").replace("\0", " ").split()


class NodeProcess:
    """A forked node, re-parented to this process: the subset of subprocess.Popen the supervisor uses."""

    def __init__(self, pid: int, argv: list[str]):
        self.pid, self.args, self.returncode = pid, argv, None

    def poll(self) -> int | None:
        if self.returncode is None:
            try:
                pid, status = os.waitpid(self.pid, os.WNOHANG)
            except ChildProcessError:  # reaped elsewhere: nothing more to learn about it
                self.returncode = -1
                return self.returncode
            if pid:
                self.returncode = os.waitstatus_to_exitcode(status)
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        end = None if timeout is None else time.monotonic() + timeout
        while self.poll() is None:
            if end is not None and time.monotonic() > end:
                raise subprocess.TimeoutExpired(self.args, timeout)
            time.sleep(0.005)
        return self.returncode

    def send_signal(self, sig: int) -> None:
        if self.poll() is None:
            os.kill(self.pid, sig)

    def terminate(self) -> None:
        self.send_signal(signal.SIGTERM)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)


class ForkServer:
    """The supervisor's end: start() the server, spawn() nodes through it, close() at the end."""

    def __init__(self, log_path: Path, env: dict[str, str]):
        self.log_path, self.env, self.proc, self.answers = log_path, env, None, None

    def start(self) -> bool:
        if not set_subreaper(True):
            return False
        try:
            with open(self.log_path, "ab") as log:
                self.proc = subprocess.Popen([sys.executable, "-u", "-m", "coopnav.forkserver"], stdin=subprocess.PIPE,
                                             stdout=subprocess.PIPE, stderr=log, env=self.env, start_new_session=True)  # fmt: skip
        except OSError:
            set_subreaper(False)
            return False
        self.answers = _Inbox(self.proc.stdout.fileno())
        return True

    @property
    def pid(self) -> int | None:
        return None if self.proc is None else self.proc.pid

    def spawn(self, argv: list[str], env: dict[str, str], log_path: Path) -> NodeProcess | None:
        """The node of `python -m MODULE ARGS...` forked by the server; None if it cannot (then use Popen)."""
        if self.proc is None or self.proc.poll() is not None or len(argv) < 3 or argv[1] != "-m":
            return None
        try:
            _send(self.proc.stdin, {"module": argv[2], "args": argv[3:], "env": env, "log": str(log_path),
                                    "cwd": os.getcwd()})  # fmt: skip
            answer = self.answers.next()
        except (OSError, ValueError):
            return None
        if not answer or "pid" not in answer:
            return None
        return NodeProcess(int(answer["pid"]), argv)

    def close(self) -> None:
        if self.proc is not None:
            try:
                self.proc.stdin.close()  # the server ends at the end of its input
                self.proc.wait(timeout=5)
            except (OSError, subprocess.TimeoutExpired):
                self.proc.kill()
                self.proc.wait()
        set_subreaper(False)


# ---------------------------------------------------------------------- the server process
def _name_process(argv: list[str]) -> None:
    """The node's own command line in ps, top and /proc/<pid>/cmdline (tools find nodes by it), not the server's."""
    try:
        import setproctitle
    except ImportError:
        return
    setproctitle.setproctitle(" ".join(argv))


def _run_node(request: dict) -> None:
    """In the forked node: its session, output, environment, then its module as __main__; never returns."""
    import runpy

    from coopnav import parent_watch

    code = 1
    try:
        os.setsid()
        _name_process([sys.executable, "-m", request["module"], *request["args"]])
        for sig in (signal.SIGTERM, signal.SIGINT, signal.SIGPIPE, signal.SIGCHLD):
            signal.signal(sig, signal.SIG_DFL)
        log = os.open(request["log"], os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        null = os.open(os.devnull, os.O_RDONLY)
        os.dup2(null, 0)
        os.dup2(log, 1)
        os.dup2(log, 2)
        os.close(log)
        os.close(null)
        os.environ.clear()
        os.environ.update(request["env"])
        parent_watch.await_adoption()  # then the node's stop handlers watch the supervisor, not the middle parent
        os.chdir(request["cwd"])
        sys.argv = [request["module"], *request["args"]]
        runpy.run_module(request["module"], run_name="__main__", alter_sys=True)
        code = 0
    except SystemExit as e:
        code = 0 if e.code is None else e.code if isinstance(e.code, int) else 1
        if code == 1 and not isinstance(e.code, int):
            print(e.code, file=sys.stderr)  # sys.exit("message"), as Python prints it
    except BaseException:  # noqa: BLE001 - a node's crash is reported in its log, as Python would
        import traceback

        traceback.print_exc()
    finally:
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        finally:
            os._exit(code)


class _Inbox:
    """Length-prefixed requests read from a descriptor, with a look that does not block (select)."""

    def __init__(self, fd: int):
        self.fd, self.buffer = fd, bytearray()

    def _complete(self) -> bool:
        return len(self.buffer) >= _HEADER.size and len(self.buffer) >= _HEADER.size + _HEADER.unpack_from(self.buffer)[0]

    def waiting(self) -> bool:
        import select

        return self._complete() or bool(select.select([self.fd], [], [], 0)[0])

    def next(self) -> dict | None:
        """The next request; None at the end of the input."""
        while not self._complete():
            chunk = os.read(self.fd, 65536)
            if not chunk:
                return None
            self.buffer += chunk
        (n,) = _HEADER.unpack_from(self.buffer)
        request = json.loads(bytes(self.buffer[_HEADER.size : _HEADER.size + n]))
        del self.buffer[: _HEADER.size + n]
        return request


def serve() -> None:
    """Import PRELOAD, then fork a node per request on stdin until it closes (WHEN_IDLE imported between them)."""
    import importlib

    answers = os.fdopen(os.dup(1), "wb")  # the answers' own descriptor: a stray print goes to the log instead
    os.dup2(2, 1)
    for name in PRELOAD:
        importlib.import_module(name)
    later, inbox = list(WHEN_IDLE), _Inbox(0)
    while True:
        while later and not inbox.waiting():
            name = later.pop(0)
            try:
                importlib.import_module(name)
            except Exception as e:  # noqa: BLE001 - its node imports it again and says what is wrong
                print(f"forkserver: {name} not preloaded: {e}", file=sys.stderr)
        request = inbox.next()
        if request is None:
            break
        r, w = os.pipe()
        middle = os.fork()
        if middle == 0:  # the middle parent: forks the node, tells its pid, exits (the node is re-parented)
            os.close(r)
            node = os.fork()
            if node == 0:
                os.close(w)
                answers.close()
                _run_node(request)
            os.write(w, str(node).encode())
            os._exit(0)
        os.close(w)
        pid = b""
        while chunk := os.read(r, 32):
            pid += chunk
        os.close(r)
        os.waitpid(middle, 0)
        _send(answers, {"pid": int(pid)} if pid else {"error": "fork failed"})


if __name__ == "__main__":
    serve()
