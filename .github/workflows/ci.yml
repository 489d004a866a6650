# CI on GitHub Actions: a pinned install, lint, the tests, then `wb pipeline all` fetching
# every stage it can from a cache store that actions/cache keeps between runs
# (docs/pipeline.md, "CI recipe"). .ci/run is the same check from cold, plus a second clone.
name: ci

on:
  push:
  pull_request:

env:
  PYTHON: "3.11"
  WB_CACHE_STORE: ${{ github.workspace }}/../wb-store   # outside the checkout
  MPLBACKEND: Agg
  PYTHONUNBUFFERED: "1"

jobs:
  ci:
    runs-on: ubuntu-latest
    steps:
      - uses: actions/checkout@v4

      - uses: actions/setup-python@v5
        with:
          python-version: ${{ env.PYTHON }}
          cache: pip
          cache-dependency-path: constraints.txt

      - name: install (pinned)
        run: python -m pip install -c constraints.txt -e '.[dev]'

      - name: lint
        run: ruff check . && ruff format --check .

      - name: tests
        run: python -m pytest

      # The store is content-addressed: an entry is used only when its stage key (code,
      # parameters, inputs, dependency files, Python/numpy/numba/pyarrow versions) matches,
      # so restoring an older store (restore-keys) is safe and fetches every stage the
      # change did not touch. The key is what the stage keys are computed from: the
      # sources, the pipeline and rig files and the dependency lock (the manifest is
      # git-ignored and written by the run, so it cannot be the key).
      - name: restore the cache store
        uses: actions/cache@v4
        with:
          path: ${{ env.WB_CACHE_STORE }}
          key: wb-store-${{ runner.os }}-py${{ env.PYTHON }}-${{ hashFiles('workbench/**/*.py', 'workbench/**/*.csv', 'pipelines/**', 'hw/**/*.toml', 'constraints.txt', 'pyproject.toml') }}
          restore-keys: |
            wb-store-${{ runner.os }}-py${{ env.PYTHON }}-

      - name: wb pipeline all (fetching what the store has)
        run: wb pipeline all --cache-from "$WB_CACHE_STORE"

      - name: wb pipeline all again (every stage cached)
        run: |
          out=$(wb pipeline all)
          printf '%s\n' "$out"
          printf '%s\n' "$out" | grep -Eq '^0 ran, [0-9]+ cached'
          wb status --check

      - name: push to the store, and keep it small
        run: |
          wb cache push --to "$WB_CACHE_STORE"
          wb cache gc --store "$WB_CACHE_STORE" --keep-last 2

      - name: the report
        uses: actions/upload-artifact@v4
        with:
          name: report
          path: reports/thesis/index.html
