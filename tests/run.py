"""The whole test suite, as `make test` runs it: the unit tests (tests/) on every core with
pytest-xdist, and beside them, in a process of their own, every notebook top to bottom in quick
mode (nbval, lax: only the cells marked NBVAL_CHECK_OUTPUT are compared). Both in quick mode
(MSR_QUICK=1) with rerun's viewer assets served locally.

The notebooks run in one process of their own, not as xdist tests: a worker whose queue runs dry
tears a notebook's kernel down between its cells. They run beside the unit tests rather than after
them because the unit tests leave a core idle much of the time (a Ray cluster or JupyterLab
starting, a subprocess importing torch). Their report is printed after the unit tests' report.

    python tests/run.py [pytest arguments for the unit tests]

TEST_JOBS (default auto: every core) sets the unit tests' workers (1: one after another).
Exit status: 0 when both passed, else the unit tests' status if they failed, else the notebooks'.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
KERNEL = "msr-tutorial"


def main(argv: list[str]) -> int:
    env = {**os.environ, "MSR_QUICK": "1", "RERUN_NOTEBOOK_ASSET": "serve-local"}
    jobs = os.environ.get("TEST_JOBS", "auto")
    notebooks_cmd = [sys.executable, "-m", "pytest", "--nbval-lax", "--nbval-kernel-name", KERNEL, "notebooks"]
    # the unit tests run no notebook: without nbval's plugin their processes do not import nbformat
    # (~2.5 CPU-s each, most of it jsonschema's optional rfc3987_syntax building its grammar)
    units_cmd = [sys.executable, "-m", "pytest", "-n", jobs, "--dist", "loadgroup", "-p", "no:nbval", "tests", *argv]
    with tempfile.TemporaryFile("w+", encoding="utf-8") as log:
        # at a lower priority: the unit tests are the longer path, the notebooks fill the cores' idle time
        nice = {"preexec_fn": lambda: os.nice(10)} if hasattr(os, "nice") else {}
        notebooks = subprocess.Popen(notebooks_cmd, stdout=log, stderr=subprocess.STDOUT, env=env, cwd=ROOT, **nice)
        try:
            units = subprocess.call(units_cmd, env=env, cwd=ROOT)
            print("\nthe notebooks (nbval, quick mode), which ran beside the unit tests:", flush=True)
            status = notebooks.wait()
        finally:
            if notebooks.poll() is None:  # Ctrl-C: stop the notebooks too
                notebooks.terminate()
                notebooks.wait()
        log.seek(0)
        sys.stdout.write(log.read())
    return units or status


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
