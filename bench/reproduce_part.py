"""How far a rerun of a committed study part moves from it: per-seed metrics and the paired verdict.

    MSR_KERNELS=native python -m msr_tutorial study uav --schedule short --parts dqn --out /tmp/native
    MSR_KERNELS=compatible python -m msr_tutorial study uav --schedule short --parts dqn --out /tmp/compatible
    python bench/reproduce_part.py data/uav_study/short/dqn /tmp/native/short/dqn /tmp/compatible/short/dqn

For each rerun: which tables are byte for byte the committed ones, the largest per-seed change of
each metric (`analysis.per_seed`) and the MSR − baseline comparison paired by seed
(`analysis.paired`: mean, 95 % paired bootstrap CI, exact sign-flip p) beside the committed one.
On another CPU the digits move (msr_tutorial.kernels); this says by how much.
"""

from __future__ import annotations

import gzip
import json
import sys
from pathlib import Path

import numpy as np

from msr_tutorial import analysis


def _table_bytes(path: Path) -> bytes:
    return gzip.decompress(path.read_bytes())


def _verdict(p) -> str:
    return f"{p['mean_diff']:+.4g} [{p['ci_low']:+.4g}, {p['ci_high']:+.4g}] p={p['p']:.3g} n={int(p['n'])}"


def summary(folder: Path):
    part = analysis.read_part(folder)
    table = analysis.per_seed(part["records"], part["evals"], part["greedy_eval"])
    return table, analysis.paired({"part": table}).loc["part"]


def main(committed: str, *reruns: str) -> None:
    base, base_paired = summary(Path(committed))
    print(f"committed: {committed}")
    for rerun in map(Path, reruns):
        kernels = json.loads((rerun / "config.json").read_text()).get("kernels")
        same = [name for name in ("records.csv.gz", "evals.csv.gz", "greedy_eval.csv.gz")
                if _table_bytes(rerun / name) == _table_bytes(Path(committed) / name)]
        table, pair = summary(rerun)
        last = kernels[-1] if kernels else None
        made = f"{last['setting']} kernels, {last['cpu_capability']}" if last else "kernels not recorded"
        print(f"\nrerun: {rerun} ({made}); byte for byte: {', '.join(same) or 'none'}")
        print(f"{'metric':18} {'seeds moved':>11} {'max |change|':>13} {'censored (committed → rerun)':>30}   "
              f"paired MSR − baseline: committed → rerun")
        for metric in base.columns:
            a, b = base[metric], table[metric]
            moved = int(((a != b) & ~(a.isna() & b.isna())).sum())
            both = a.notna() & b.notna()
            change = float(np.max(np.abs(a[both] - b[both]))) if both.any() else float("nan")
            p0, p1 = base_paired.loc[metric], pair.loc[metric]
            censored = f"{int(a.isna().sum()):>15} → {int(b.isna().sum()):<12}"
            print(f"{metric:18} {moved:>8}/{len(a)} {change:>13.4g} {censored}  {_verdict(p0)} → {_verdict(p1)}")


if __name__ == "__main__":
    if len(sys.argv) < 3:
        sys.exit(__doc__.split("\n\n")[1])
    main(*sys.argv[1:])
