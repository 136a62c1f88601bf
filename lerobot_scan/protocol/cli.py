"""Console-script entry of the protocol commands that read LeRobotDatasets in their own process.

Reading a dataset's parquet files leaves Arrow's native thread pools running, and tearing them down at
interpreter exit can abort the process ("terminate called without an active exception", SIGABRT, exit -6;
apache/arrow#34314): about 1 in 10 exits of `scan-fewshot-eval` on 2 busy cores, after its results (or its
one-line error) were already written. A recipe under ``set -e`` stops on that exit code. So these commands
flush what they wrote and leave with `os._exit`, skipping the teardown: every worker process and thread has
been joined and every file closed by then (results are written atomically).
"""

from __future__ import annotations

import logging
import os
import sys
from collections.abc import Callable


def exit_without_teardown(main: Callable[[], int]) -> Callable[[], None]:
    """The console-script entry of ``main``: run it and exit with its return code, without the
    interpreter's teardown (``cli = exit_without_teardown(main)`` at the end of each command's module)."""

    def cli() -> None:
        code = main()  # an exception propagates as usual: traceback and exit 1
        logging.shutdown()
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code or 0)

    return cli
