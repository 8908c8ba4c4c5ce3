"""The site's Sphinx extension: what a page shows where the notebook needs a kernel.

- After a cell that shows a rerun recording (`show(recording)`), the recording plays in the page:
  rerun's web viewer from the site itself (`_static/msr_viewer.js`), at the shown agent's first
  greedy frame (`record.start_frame`), paused, in the file's own layout.
- The nbval markers (`# NBVAL_CHECK_OUTPUT` ...) are not shown: they are for the tests.
- After a cell that starts a widget (its output is not saved: it needs a kernel), a note that says
  so and what on the page stands in for it; for the η explorer, a static slider over its pictures
  at every step of its slider (docs/build.py draws them with `widgets.draw_magnify`).
"""

from __future__ import annotations

import html
import json
import re
from pathlib import Path

from docutils import nodes

VIEWER_CALL = re.compile(r"\bshow\(recording\)")
RECORDING_NAME = re.compile(r"""["']recordings["'],\s*["']([\w.-]+\.rrd)["']""")
WIDGETS = {
    "eta_explorer(": "The static slider below shows the same pictures at each of its steps.",
    "sequence_explorer(": "The cell below prints how many transitions each η modifies in each of its sequences.",
    "curve_selector(": "The figure above draws every setting at once.",
    "eta_playground(": "The cell below shows one press of Train with the defaults, saved with the notebook.",
}
"""A code cell calling one of these starts a widget (msr_tutorial.widgets): what the page says instead."""
LOCAL = ("An interactive widget: it needs a running notebook (a kernel), so it does not move on this page. "
         "Run the notebook locally to move it (<code>python3 course.py lab</code>, see "
         '<a href="{prefix}index.html#run-it-yourself">Run it yourself</a>).')


def widget_calls(source: str) -> list[str]:
    """The entries of `WIDGETS` that a cell calls (at a line's start, maybe assigned; not an import)."""
    return [call for call in WIDGETS if re.search(rf"^\s*(\w+\s*=\s*)?{re.escape(call)}", source, re.M)]


def cell_source(cell: nodes.Element) -> str:
    blocks = [n for n in cell.findall(nodes.literal_block)
              if any(p.get("nb_element") == "cell_code_source" for p in _parents(n))]
    return blocks[0].astext() if blocks else ""


def _parents(node):
    while node.parent is not None:
        node = node.parent
        yield node


def code_cells(doctree) -> list[nodes.Element]:
    return [n for n in doctree.findall(nodes.container) if n.get("nb_element") == "cell_code"]


def viewer_html(prefix: str, name: str, start: int) -> str:
    return (f'<div class="msr-viewer" data-rrd="{prefix}_static/recordings/{html.escape(name)}" '
            f'data-module="{prefix}_static/rerun/file_viewer.js" data-start="{start}" '
            f'data-height="620"></div>\n'
            f'<p class="msr-viewer-caption">The recording <code>data/recordings/{html.escape(name)}</code>, '
            f"playing in rerun's web viewer (served by this site; no install). It opens paused at the shown "
            f"agent's first greedy episode (frame {start}); the timeline below plays it, the left panel picks "
            f"what is shown.</p>")


def eta_slider_html(prefix: str, frames: list[dict]) -> str:
    middle = next((k for k, f in enumerate(frames) if f["eta"] == "2"), len(frames) // 2)
    base = f"{prefix}_static/eta_explorer/"
    srcs = json.dumps([base + f["src"] for f in frames])
    etas = json.dumps([f["eta"] for f in frames])
    return (f'<div class="msr-static-slider" data-srcs=\'{html.escape(srcs)}\' data-etas=\'{html.escape(etas)}\'>'
            f'<label>η <input type="range" min="0" max="{len(frames) - 1}" step="1" value="{middle}" '
            f'aria-label="η"> <output>{frames[middle]["eta"]}</output></label>'
            f'<img src="{base}{frames[middle]["src"]}" alt="f(x) and the relative change MSR makes, at the chosen η">'
            f"</div>")


def note(text_html: str) -> nodes.Element:
    box = nodes.container(classes=["admonition", "note", "msr-widget-note"])
    box += nodes.raw("", f'<p class="admonition-title">Interactive in JupyterLab</p><p>{text_html}</p>', format="html")
    return box


NBVAL_LINE = re.compile(r"^# NBVAL_\w+\n", re.M)
"""The tests' markers for nbval (`# NBVAL_CHECK_OUTPUT`, ...): a cell's first line, not shown on the site."""


def drop_nbval_lines(cell: nodes.Element) -> None:
    for block in cell.findall(nodes.literal_block):
        text = block.astext()
        if NBVAL_LINE.search(text):
            block.children = [nodes.Text(NBVAL_LINE.sub("", text))]
            block.rawsource = block.astext()


def add_kernel_free_parts(app, doctree, docname: str) -> None:
    prefix = "../" * docname.count("/")
    static = Path(app.srcdir) / "_static"
    names: list[str] = []
    for cell in code_cells(doctree):
        drop_nbval_lines(cell)
        source = cell_source(cell)
        names += RECORDING_NAME.findall(source)
        extra: list[nodes.Node] = []
        if VIEWER_CALL.search(source):
            if not names:
                raise ValueError(f"{docname}: a cell shows `recording` but no cell before it names a .rrd file")
            from msr_tutorial.record import start_frame

            start = start_frame(static / "recordings" / names[-1])
            extra.append(nodes.raw("", viewer_html(prefix, names[-1], start), format="html"))
        for call in widget_calls(source):
            extra.append(note(LOCAL.format(prefix=prefix) + " " + WIDGETS[call]))
            if call == "eta_explorer(":
                frames = json.loads((static / "eta_explorer" / "frames.json").read_text(encoding="utf-8"))
                extra.append(nodes.raw("", eta_slider_html(prefix, frames), format="html"))
        if extra:
            parent = cell.parent
            at = parent.index(cell) + 1
            for k, node in enumerate(extra):
                parent.insert(at + k, node)


def setup(app):
    app.connect("doctree-resolved", add_kernel_free_parts)
    app.add_js_file("msr_viewer.js", type="module")
    return {"parallel_read_safe": True, "parallel_write_safe": True}
