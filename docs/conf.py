"""Sphinx configuration of the course's website (`make site`, `python3 course.py site`).

docs/build.py copies this folder and the committed notebooks into a staging folder and runs
Sphinx on it; nothing here executes a notebook (their saved outputs are the full runs).
"""

import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent / "_ext"))

project = "msr-tutorial"
author = "the msr-tutorial authors"
copyright = "the msr-tutorial authors"
html_title = "MSR, tested: a deep-RL paper reproduced"

extensions = ["myst_nb", "sphinx.ext.mathjax", "msr_site"]

# The notebooks are rendered as committed: their outputs are the full runs (README, "How data/ was made").
nb_execution_mode = "off"
nb_merge_streams = True
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence"]
myst_heading_anchors = 3

exclude_patterns = ["_build", "**.ipynb_checkpoints", "_*.md", "_verdict.html"]  # _*: parts of index.md

html_theme = "sphinx_book_theme"
REPOSITORY = os.environ.get("MSR_SITE_REPOSITORY", "")
"""https://github.com/OWNER/NAME, set by the Pages workflow (.github/workflows/pages.yml); empty
for a local build (no repository button)."""
html_theme_options = {
    "use_download_button": True,
    "use_fullscreen_button": True,
    "use_repository_button": bool(REPOSITORY),
    "repository_url": REPOSITORY or None,
    "repository_branch": "main",
    "show_toc_level": 2,
    "home_page_in_toc": True,
    "navigation_with_keys": False,
}
html_context = {"default_mode": "auto"}  # without it the theme logs "invalid theme mode" on every page
html_static_path = ["_static"]
html_css_files = ["msr_site.css"]
html_copy_source = True
html_show_sourcelink = False
html_last_updated_fmt = None

# MathJax 3 from the site itself (docs/build.py copies it into _static/mathjax): no CDN.
mathjax_path = "mathjax/tex-chtml.js"

suppress_warnings = ["myst.header"]  # notebooks start at "#" and some skip a level
