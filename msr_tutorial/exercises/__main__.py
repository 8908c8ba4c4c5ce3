"""`python -m msr_tutorial.exercises [NOTEBOOK ...]` (`make exercises`): write the exercise cells
into the notebooks (default: every numbered one) and their solutions notebooks."""

import sys
from pathlib import Path

from . import write

write([Path(p) for p in sys.argv[1:]] or sorted(Path("notebooks").glob("[0-9]*.ipynb")))
