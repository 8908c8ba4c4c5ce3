"""msr-tutorial: MSR, "magnify saltatory reward", with the DQN family, for teaching and checking.

    import msr_tutorial
    msr_tutorial.msr_reward(10.0, 1.0, eta=2)          # 14.44: the paper's method, eq. 8–13
    table = msr_tutorial.train(msr_tutorial.Config(episodes=300, seeds=range(3), msr=True))

Importing the package registers `msr_tutorial/GridMaze-v0` with Gymnasium.
"""

from pathlib import Path

from . import kernels

kernels.apply()  # MSR_KERNELS=compatible: before torch chooses its kernels (msr_tutorial.kernels)

from . import envs  # noqa: E402
from .config import Config  # noqa: E402
from .metrics import average_reward, convergence_episode, hit_rate, summarize  # noqa: E402
from .msr import magnify, msr_reward  # noqa: E402
from .records import frame, provenance, read_records, select, write_records  # noqa: E402
from .runs import train  # noqa: E402

__all__ = ["envs", "kernels", "data_path", "quick", "magnify", "msr_reward", "Config", "train", "read_records",
           "write_records", "select", "frame", "provenance", "hit_rate", "convergence_episode", "average_reward",
           "summarize"]
__version__ = "0.1.0"

DATA = Path(__file__).resolve().parent.parent / "data"


def data_path(*parts: str) -> Path:
    """A file or folder under the repository's data/ folder, checked against data/MANIFEST.sha256
    (`manifest.check`; for a folder, every file listed under it): the notebooks open data/ through
    it, so a missing or changed file stops the first cell that reads it, with one line naming the
    file and the command that restores or remakes it (not a traceback, nor errors in later cells)."""
    from . import manifest

    return manifest.check(DATA.joinpath(*parts), DATA)


def quick() -> bool:
    """True in quick mode: the environment variable MSR_QUICK=1, which `make test` sets. The
    notebooks' live training cells then train a short version, so the tests take minutes."""
    import os

    return os.environ.get("MSR_QUICK") == "1"
