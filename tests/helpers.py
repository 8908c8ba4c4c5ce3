"""What several test files share: the tiny run's command-line arguments and config, the
command line run in this process, and the cell-time table's columns."""

import importlib.util
from pathlib import Path

from msr_tutorial.__main__ import main

QUICK = ["--episodes", "5", "--learning-starts", "50", "--hidden", "8", "--buffer-size", "500", "--no-progress"]
"""The tiny run on the command line: seconds, every file a run writes."""
SMALL = dict(episodes=5, learning_starts=50, buffer_size=500, hidden=(8,))
"""The same tiny run as `Config` fields."""


def cli(args, capsys):
    """Run `python -m msr_tutorial ARGS` in this process: (exit status, stdout, stderr)."""
    try:
        code = main([str(a) for a in args])
    except SystemExit as e:
        code = e.code
    out, err = capsys.readouterr()
    return code, out, err


def one_line_error(code, err, *words):
    """The command refused its input in one line (exit status 2, no traceback) naming `words`."""
    assert code == 2, err
    assert "Traceback" not in err and err.count("\n") == 1 and err.startswith("python -m msr_tutorial: error: ")
    for w in words:
        assert w in err, (w, err)


def _cell_times():
    """bench/cell_times.py as a module (bench/ is not a package): the table's writer owns its columns."""
    spec = importlib.util.spec_from_file_location("cell_times", Path(__file__).parents[1] / "bench" / "cell_times.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


CELL_TIMES_COLUMNS = _cell_times().COLUMNS
"""data/timing/cell_times.csv's columns, as bench/cell_times.py writes them."""
