# The course as a website on GitHub Pages: `python course.py site` (what `make site` runs) on every push to
# main, then the built site/ published. Nothing runs a notebook: the pages are the committed notebooks with
# their saved full-run outputs. Settings → Pages → Source: "GitHub Actions" (once, by the repository's owner).
name: site

on:
  push:
    branches: [main]
  workflow_dispatch:

permissions:
  contents: read
  pages: write
  id-token: write

concurrency:
  group: pages
  cancel-in-progress: true

jobs:
  build:
    runs-on: ubuntu-24.04
    timeout-minutes: 30
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
      # PyPI's Linux torch is the CUDA build (GBs of packages the site does not use): the CPU build first,
      # then course.py installs the rest of environment.txt beside it.
      - name: torch's CPU build
        run: |
          python -m venv .venv
          .venv/bin/pip install --quiet torch==2.13.0 --index-url https://download.pytorch.org/whl/cpu
      - name: make site
        run: python course.py site
        env:
          MSR_SITE_REPOSITORY: ${{ github.server_url }}/${{ github.repository }}
      - uses: actions/configure-pages@v5
      - uses: actions/upload-pages-artifact@v3
        with:
          path: site

  deploy:
    needs: build
    runs-on: ubuntu-24.04
    environment:
      name: github-pages
      url: ${{ steps.deployment.outputs.page_url }}
    steps:
      - id: deployment
        uses: actions/deploy-pages@v4
