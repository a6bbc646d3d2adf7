"""The embedded Zenoh router: every other process connects to it as a client."""

from __future__ import annotations

import argparse
import logging
import sys
import threading

from coopnav import bus
from coopnav.stopsignal import end_process, install_stop_handlers

log = logging.getLogger("router")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m services.router", description=__doc__)
    parser.add_argument("--listen", action="append", default=None, help="endpoint to listen on (repeatable)")
    parser.add_argument("--connect", default=None, help="another router to connect to (multi-host)")
    parser.add_argument("--scenario", default=None, help="accepted for uniformity; unused")
    parser.add_argument("--log-level", default="INFO")
    args = parser.parse_args(argv)
    logging.basicConfig(level=args.log_level, format="%(asctime)s router %(levelname)s %(message)s", stream=sys.stderr)
    listen = args.listen or [bus.router_endpoint()]
    stop = threading.Event()
    install_stop_handlers(stop)
    bus.init_zenoh_log()
    try:
        with bus.open_session(args.connect, mode="router", listen=listen) as session:
            token = session.liveliness().declare_token("sys/alive/router")
            log.info("router listening on %s", ", ".join(listen))
            # Timed waits, as Node.spin's: Python runs signal handlers in the main thread only, between waits.
            while not stop.wait(0.2):
                pass
            token.undeclare()
    except Exception as e:  # e.g. port already in use
        print(f"router error: cannot listen on {', '.join(listen)}: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    # As every service does (coopnav.service_main.run_service): the session is closed, so the interpreter's
    # teardown is skipped. With it, 3 of 59 stops of a router and three services SIGTERMed together, two CPU
    # burners beside, hung until killed, without the stuck-stop dump; 0 of 90 so (with the timed waits above; a
    # SIGTERM sent to each of the router's threads in turn, tgkill, ended the old untimed wait too, so the
    # teardown is the likely cause). The CI run's "router hung" (test_gateway) was most likely such a stop.
    end_process(main())
