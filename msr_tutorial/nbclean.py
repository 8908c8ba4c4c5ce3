"""Keep saved notebooks free of what only makes sense in the session that ran them.

A notebook saved after a run carries, besides its outputs:

- the widget state (`metadata.widgets`): it points rerun's viewer at the asset server of that
  session's kernel, a port that is closed when the notebook is opened next
  (`net::ERR_CONNECTION_REFUSED`, `[anywidget] Failed to initialize model`);
- widget outputs (`application/vnd.jupyter.widget-view+json`): live views of that state, whose
  text form is a raw repr such as `VBox(children=(HTML(value=''), <rerun_notebook.Viewer ...>))`;
- rerun_notebook's announcement of its asset server in the cell that first imported it;
- `outputs` and `execution_count` on markdown cells, which nbformat does not allow (ruff refuses
  such a notebook);
- a kernelspec other than the one `make lab` registers (`KERNELSPEC`): JupyterLab rewrites it as
  the notebook opens, so the notebook opens "modified" and asks to be saved on close.

`clean` removes exactly these (content and every other output stay as they are), `problems` names
them; `python -m msr_tutorial.nbclean [--check] FILE.ipynb ...` cleans files in place (`make
strip-notebooks`) or, with `--check`, lists what is left and exits 1. A unit test checks every
committed notebook.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

WIDGET_VIEW = "application/vnd.jupyter.widget-view+json"
KERNELSPEC = {"display_name": "Python (msr-tutorial)", "language": "python", "name": "msr-tutorial"}
"""The kernel `make lab` registers (`ipykernel install --name msr-tutorial --display-name ...`)."""
ASSET_SERVER_LINE = re.compile(r"^(Starting asset server due to RERUN_NOTEBOOK_ASSET=.*|Loading assets into memory…|"
                               r"Serving rerun notebook assets at http://\S+)\n?$")


def _stream_text(output: dict) -> str:
    text = output.get("text", "")
    return "".join(text) if isinstance(text, list) else text


def _without_asset_server_lines(text: str) -> str:
    return "".join(line for line in text.splitlines(keepends=True) if not ASSET_SERVER_LINE.match(line))


def problems(nb: dict) -> list[str]:
    """What `clean` would remove from the notebook `nb` (its JSON as a dict), one line each."""
    found = []
    if "widgets" in nb.get("metadata", {}):
        found.append("metadata.widgets: saved widget state")
    kernelspec = nb.get("metadata", {}).get("kernelspec")
    if kernelspec != KERNELSPEC:
        found.append(f"metadata.kernelspec: {kernelspec} (not the registered {KERNELSPEC})")
    for i, cell in enumerate(nb.get("cells", [])):
        if cell.get("cell_type") != "code":
            extra = sorted({"outputs", "execution_count"} & set(cell))
            if extra:
                found.append(f"cell {i} ({cell.get('cell_type')}): {', '.join(extra)} (not allowed by nbformat)")
            continue
        for output in cell.get("outputs", []):
            if WIDGET_VIEW in output.get("data", {}):
                found.append(f"cell {i}: a widget output (live only; text: "
                             f"{''.join(output['data'].get('text/plain', ''))[:60]!r})")
            elif output.get("output_type") == "stream":
                text = _stream_text(output)
                if _without_asset_server_lines(text) != text:
                    found.append(f"cell {i}: rerun_notebook's asset-server lines")
    return found


def clean(nb: dict) -> dict:
    """`nb` without saved widget state, widget outputs, asset-server lines and markdown outputs, with
    the registered kernelspec."""
    nb = json.loads(json.dumps(nb))
    nb.get("metadata", {}).pop("widgets", None)
    nb.setdefault("metadata", {})["kernelspec"] = dict(KERNELSPEC)
    for cell in nb.get("cells", []):
        if cell.get("cell_type") != "code":
            cell.pop("outputs", None)
            cell.pop("execution_count", None)
            continue
        outputs = []
        for output in cell.get("outputs", []):
            if WIDGET_VIEW in output.get("data", {}):
                continue
            if output.get("output_type") == "stream":
                text = _without_asset_server_lines(_stream_text(output))
                if not text:
                    continue
                output["text"] = text.splitlines(keepends=True)
            outputs.append(output)
        cell["outputs"] = outputs
    return nb


def dumps(nb: dict) -> str:
    """A notebook's JSON as Jupyter writes it (one-space indent, UTF-8 text, a final newline)."""
    return json.dumps(nb, indent=1, ensure_ascii=False) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m msr_tutorial.nbclean", description=__doc__.splitlines()[0])
    parser.add_argument("files", nargs="+", type=Path, metavar="FILE.ipynb")
    parser.add_argument("--check", action="store_true", help="change nothing; list what is left, exit 1 if any")
    args = parser.parse_args(argv)
    left = 0
    for path in args.files:
        text = path.read_text(encoding="utf-8")
        nb = json.loads(text)
        if args.check:
            for line in problems(nb):
                print(f"{path}: {line}")
                left += 1
        elif dumps(clean(nb)) != text:
            path.write_text(dumps(clean(nb)), encoding="utf-8")
            print(f"cleaned {path}")
    return 1 if left else 0


if __name__ == "__main__":
    sys.exit(main())
