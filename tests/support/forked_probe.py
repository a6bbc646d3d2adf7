"""A process for tests/test_forkserver.py: writes what it sees of itself to argv[1] (JSON), prints a line on
stdout and stderr, then exits with argv[2] ("raise": an uncaught exception; "sleep": waits to be signalled)."""

from __future__ import annotations

import json
import os
import sys
import time

if __name__ == "__main__":
    out, how = sys.argv[1], sys.argv[2]
    with open(out, "w") as f:
        json.dump({"argv": sys.argv, "pid": os.getpid(), "ppid": os.getppid(), "sid": os.getsid(0), "cwd": os.getcwd(),
                   "probe_env": os.environ.get("PROBE_ENV"), "server_only": os.environ.get("SERVER_ONLY"),
                   "main": __name__, "numpy_loaded": "numpy" in sys.modules}, f)  # fmt: skip
    print("probe stdout", flush=True)
    print("probe stderr", file=sys.stderr, flush=True)
    if how == "raise":
        raise RuntimeError("probe failed on purpose")
    if how == "sleep":
        time.sleep(60)
    sys.exit(int(how))
