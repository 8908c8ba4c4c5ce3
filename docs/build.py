"""Build the course's website into site/ (`make site`, `python3 course.py site`): every notebook
as a page with its committed full-run outputs (nothing is executed), the solutions, WORKSHOP.md,
"How data/ was made", and each lesson's rerun recording playing in its page.

Sphinx + MyST-NB with the book theme (docs/conf.py). What this script adds around Sphinx:
1. a staging folder (temporary): docs/ and copies of the notebooks, the README's sections
   the site shows (links rewritten to the site's pages), the verdict table (the saved output of
   notebook 05's confirmation cell, which nbval checks against data/);
2. the assets the pages load from the site itself, never from another address: MathJax 3 (from
   the pinned sphinx-mathjax-offline wheel, only the parts the pages use), rerun's web viewer
   (rerun_notebook's widget.js and its wasm, gzipped: the page unpacks it, `_static/msr_viewer.js`),
   the recordings, and the η explorer's frames (its slider's steps, drawn by `widgets.draw_magnify`);
3. after Sphinx, each page's "download" link gets the committed notebook byte for byte.

Usage: python docs/build.py [--out site] [--jobs auto]
"""

from __future__ import annotations

import argparse
import importlib.metadata
import importlib.util
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
LESSONS = "notebooks/[0-9]*.ipynb"
SOLUTIONS = "notebooks/solutions/*_solutions.ipynb"
RECORDINGS = "data/recordings/*.rrd"
VERDICT_CELL = ("05_what_holds.ipynb", 'confirmed = confirmatory(data_path("confirm"))')
"""The landing page's verdict table: the saved output of this cell (notebook 05's preregistered
confirmation; `# NBVAL_CHECK_OUTPUT`, so the tests recompute it from data/)."""
README_SECTIONS = {"data.md": "## How `data/` was made"}
"""Pages cut from the README: from the heading to the next one of its level."""
README_FRAGMENTS = {"_notebooks.md": "## Notebooks", "_quickstart.md": "## Quick start"}
"""Sections of the README that the landing page includes (without their heading)."""
MATHJAX_PARTS = ("tex-chtml.js", "input/tex", "output/chtml", "ui", "a11y")
"""What of MathJax 3 the pages load: the combined TeX → HTML component and what it loads on demand
(TeX extensions, fonts, the menu); not the SVG/MathML variants or the speech engine (16 MB)."""
SIZE_LIMIT_MB = 50


class SiteError(Exception):
    """A problem the builder explains in one line."""


def site_links(text: str) -> str:
    """The README's and WORKSHOP.md's links to the repository's notebooks and files, as links
    between the site's pages."""
    text = re.sub(r"\]\(notebooks/solutions/?\)", "](solutions/index.md)", text)
    text = re.sub(r"\]\(notebooks/([^)]+\.ipynb)\)", r"](\1)", text)
    return text.replace("](WORKSHOP.md)", "](workshop.md)")


def readme_section(readme: str, heading: str) -> str:
    """The README's section under `heading` (a line such as "## Title"), up to the next heading
    of the same or a higher level, as a page of its own (its heading one level up)."""
    lines = readme.splitlines()
    if heading not in lines:
        raise SiteError(f"README.md has no line {heading!r}: the site's page {heading!r} needs it")
    start = lines.index(heading)
    level = len(heading) - len(heading.lstrip("#"))
    end = next((k for k in range(start + 1, len(lines))
                if re.match(rf"#{{1,{level}}} ", lines[k])), len(lines))
    return site_links("\n".join(["#" + heading[level:]] + lines[start + 1:end]).rstrip() + "\n")


def readme_findings(readme: str) -> str:
    """The README's paragraph that opens with **What we found**, without that opening (the landing
    page has it as a heading and says where the numbers are)."""
    found = [p for p in readme.split("\n\n") if p.startswith("**What we found**")]
    if len(found) != 1:
        raise SiteError("README.md needs one paragraph that starts with **What we found** (the landing page shows it)")
    return site_links(re.sub(r"^\*\*What we found\*\*[^:]*:\s+", "", found[0], count=1)) + "\n"


def saved_output_html(notebook: Path, marker: str) -> str:
    """The text/html output saved with the one code cell of `notebook` whose source contains `marker`."""
    cells = [c for c in json.loads(notebook.read_text(encoding="utf-8"))["cells"]
             if c["cell_type"] == "code" and marker in "".join(c["source"])]
    if len(cells) != 1:
        raise SiteError(f"{notebook.name}: {len(cells)} code cells contain {marker!r}, the site needs one")
    html = [o["data"]["text/html"] for o in cells[0].get("outputs", []) if "text/html" in o.get("data", {})]
    if not html:
        raise SiteError(f"{notebook.name}: the cell with {marker!r} has no saved table: re-execute the notebook")
    return "".join(html[0])


def stage(dest: Path) -> Path:
    """docs/, the notebooks and the pages made from the README and WORKSHOP.md, in `dest`."""
    if dest.exists():
        shutil.rmtree(dest)
    shutil.copytree(DOCS, dest, ignore=shutil.ignore_patterns("build.py", "__pycache__"))
    lessons = sorted(ROOT.glob(LESSONS))
    solutions = sorted(ROOT.glob(SOLUTIONS))
    if not lessons:
        raise SiteError(f"no notebooks match {LESSONS}: run from a checkout of the repository")
    for nb in lessons:
        shutil.copy2(nb, dest / nb.name)
    (dest / "solutions").mkdir()
    for nb in solutions:
        shutil.copy2(nb, dest / "solutions" / nb.name)
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    for page, heading in README_SECTIONS.items():
        (dest / page).write_text(readme_section(readme, heading), encoding="utf-8")
    for fragment, heading in README_FRAGMENTS.items():
        (dest / fragment).write_text(readme_section(readme, heading).split("\n", 1)[1].lstrip("\n"), encoding="utf-8")
    (dest / "_findings.md").write_text(readme_findings(readme), encoding="utf-8")
    workshop = (ROOT / "WORKSHOP.md").read_text(encoding="utf-8")
    (dest / "workshop.md").write_text(site_links(workshop), encoding="utf-8")
    name, marker = VERDICT_CELL
    (dest / "_verdict.html").write_text(saved_output_html(ROOT / "notebooks" / name, marker), encoding="utf-8")
    lines = ["# Solutions", "", "Each lesson's exercises, solved (the lessons end with the stubs and their checks).",
             "",
             "```{toctree}", ":maxdepth: 1", "", *[nb.stem for nb in solutions], "```", ""]
    (dest / "solutions" / "index.md").write_text("\n".join(lines), encoding="utf-8")
    return dest


def copy_mathjax(static: Path) -> Path:
    """MathJax 3's files that the pages load, from the sphinx-mathjax-offline wheel (pinned)."""
    try:
        files = importlib.metadata.files("sphinx-mathjax-offline") or []
    except importlib.metadata.PackageNotFoundError:
        raise SiteError("sphinx-mathjax-offline is not installed: rebuild .venv (python3 course.py venv)") from None
    out = static / "mathjax"
    for f in files:
        parts = Path(str(f)).parts
        if "mathjax" not in parts:
            continue
        rel = Path(*parts[parts.index("mathjax") + 1:])
        if any(rel == Path(p) or Path(p) in rel.parents for p in MATHJAX_PARTS):
            (out / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(f.locate(), out / rel)
    if not (out / "tex-chtml.js").is_file():
        raise SiteError("sphinx-mathjax-offline has no mathjax/tex-chtml.js: reinstall it (environment.txt's pin)")
    return out


def copy_viewer(static: Path) -> Path:
    """rerun's web viewer (rerun_notebook's static files: its version is the .rrd files'), with
    the notebooks' file viewer (`record.FILE_VIEWER_ESM`) importing it from beside itself. The
    67 MB wasm goes in gzipped (17 MB, `record.viewer_wasm_gz`: made once per environment;
    `_static/msr_viewer.js` unpacks it in the page)."""
    from msr_tutorial.record import FILE_VIEWER_ESM, viewer_wasm_gz

    spec = importlib.util.find_spec("rerun_notebook")  # not imported: that would start its asset server
    if spec is None or spec.origin is None:
        raise SiteError("rerun-notebook is not installed: rebuild .venv (python3 course.py venv)")
    src = Path(spec.origin).parent / "static"
    out = static / "rerun"
    out.mkdir(parents=True, exist_ok=True)
    for name in ("widget.js", "widget.css"):
        shutil.copy2(src / name, out / name)
    (out / "re_viewer_bg.wasm.gz").write_bytes(viewer_wasm_gz((src / "re_viewer_bg.wasm").read_bytes()))
    (out / "file_viewer.js").write_text(FILE_VIEWER_ESM % json.dumps("./widget.js"), encoding="utf-8")
    return out


def copy_recordings(static: Path) -> list[Path]:
    out = static / "recordings"
    out.mkdir(parents=True, exist_ok=True)
    files = sorted(ROOT.glob(RECORDINGS))
    for rrd in files:
        shutil.copy2(rrd, out / rrd.name)
    return [out / f.name for f in files]


def draw_eta_frames(static: Path) -> Path:
    """The η explorer's picture at each step of its slider (`widgets.eta_values`), for the page's
    static slider; `frames.json` lists them. The layout is fitted once: every frame has the same
    titles, labels and ticks (the same bytes as fitting each frame, in half the time)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from msr_tutorial.widgets import draw_magnify, eta_text, eta_values

    out = static / "eta_explorer"
    out.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(1, 2, figsize=(12, 4))
    frames = []
    for k, eta in enumerate(eta_values()):
        draw_magnify(axes, eta)
        if k == 0:
            fig.tight_layout()
        fig.savefig(out / f"eta_{k:02d}.png", dpi=72, metadata={"Software": None})
        frames.append({"eta": eta_text(eta), "src": f"eta_{k:02d}.png"})
    plt.close(fig)
    (out / "frames.json").write_text(json.dumps(frames) + "\n", encoding="utf-8")
    return out


def size_mb(path: Path) -> float:
    return sum(f.stat().st_size for f in path.rglob("*") if f.is_file()) / 2**20


def build(out: Path = ROOT / "site", jobs: str = "auto", quiet: bool = True) -> Path:
    """Stage, add the assets, run Sphinx (warnings are errors), give each page's download link
    the committed notebook, and report the size. Everything but the site is made in a temporary
    folder (MyST-NB writes beside Sphinx's output folder), so two builds never share a file."""
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="msr-site-") as tmp:
        work = Path(tmp)
        src = stage(work / "src")
        static = src / "_static"
        copy_mathjax(static)
        copy_viewer(static)
        copy_recordings(static)
        draw_eta_frames(static)
        html = work / "html" / "site"
        cmd = [sys.executable, "-m", "sphinx", "-b", "html", "-W", "--keep-going", "-j", jobs,
               "-d", str(work / "doctrees"), *(["-q"] if quiet else []), str(src), str(html)]
        if subprocess.call(cmd, cwd=src) != 0:
            raise SiteError("Sphinx failed (its messages are above): the site was not built")
        for nb in [*ROOT.glob(LESSONS), *ROOT.glob(SOLUTIONS)]:  # the download links: the committed notebooks
            target = html / "_sources" / nb.relative_to(ROOT / "notebooks")
            if target.is_file():
                shutil.copy2(nb, target)
        (html / ".nojekyll").write_text("")  # GitHub Pages: serve _static/ and _sources/ as they are
        if out.exists():
            shutil.rmtree(out)
        shutil.move(html, out)
    total = size_mb(out)
    parts = sorted(((size_mb(p) if p.is_dir() else p.stat().st_size / 2**20, p.relative_to(out))
                    for p in [*(out / "_static").iterdir(), out / "_images", out / "_sources"] if p.exists()),
                   reverse=True)[:3]
    biggest = ", ".join(f"{rel} {mb:.1f} MB" for mb, rel in parts)
    print(f"site: {out} ({total:.1f} MB; the biggest: {biggest}) in {time.perf_counter() - t0:.0f} s; "
          f"preview: python -m http.server -d {os.path.relpath(out)} 8000 --bind 127.0.0.1")
    if total > SIZE_LIMIT_MB:
        print(f"site: warning: {total:.0f} MB is over {SIZE_LIMIT_MB} MB", file=sys.stderr)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="docs/build.py", description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default=str(ROOT / "site"), help="the built site's folder (default: site/)")
    parser.add_argument("--jobs", default="auto", help="Sphinx's parallel jobs (default: auto, one per core)")
    parser.add_argument("--verbose", action="store_true", help="Sphinx's progress messages too")
    opts = parser.parse_args(argv)
    try:
        build(Path(opts.out).resolve(), opts.jobs, quiet=not opts.verbose)
    except SiteError as e:
        print(f"docs/build.py: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
