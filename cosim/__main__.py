import os
import signal
import sys


def _early(signum, frame):
    # a signal while the modules load, before the CLI's own handlers: leave as the CLI would
    sys.stderr.write(f"interrupted ({signal.Signals(signum).name}) before the command started\n")
    os._exit(130)


signal.signal(signal.SIGINT, _early)
signal.signal(signal.SIGTERM, _early)

from cosim.cli import entry  # noqa: E402 -- after the handlers, on purpose

entry()
