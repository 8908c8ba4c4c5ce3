"""The test tiers' xdist groups really group (the root conftest.py: one worker runs every test of a
group, e.g. the browser tests with their one JupyterLab, the Ray tests, whose `--address auto` would
find another test's cluster).

pytest-xdist 3.8 tells its scheduler a test's group by appending "@group" to the test's node id; with
pytest 9.2 that append no longer takes effect (pytest-xdist#1386) and `--dist loadgroup` silently
spreads a group over the workers like `--dist load`. This is why environment.txt pins pytest 9.1.1;
this test fails if a pin change brings that back.
"""

import re
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_a_group_runs_on_one_worker(tmp_path):
    shutil.copy(ROOT / "conftest.py", tmp_path / "conftest.py")  # the suite's own grouping rules
    (tmp_path / "tests" / "browser").mkdir(parents=True)
    quick = "import time\n\n" + "".join(f"def test_{k}():\n    time.sleep(0.2)\n\n\n" for k in range(6))
    (tmp_path / "tests" / "browser" / "test_in_a_browser.py").write_text(quick)
    (tmp_path / "tests" / "test_other.py").write_text(quick)
    # without the plugins these tests do not use (nbval's import alone is ~2.5 CPU-s in each of 3 processes)
    run = subprocess.run([sys.executable, "-m", "pytest", "-n", "2", "--dist", "loadgroup", "-v", "-p",
                          "no:cacheprovider", "-p", "no:nbval", "-p", "no:hypothesispytest", "tests"], cwd=tmp_path,
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stdout[-2000:]
    ran = re.findall(r"\[(gw\d)\] .*PASSED (tests/\S+)", run.stdout)
    browser = {worker for worker, test in ran if "/browser/" in test}
    assert len(ran) == 12 and len(browser) == 1, ran
    assert all(test.endswith("@browser") for _, test in ran if "/browser/" in test), ran
    assert len({worker for worker, _ in ran}) == 2, ran  # the rest is spread over both
