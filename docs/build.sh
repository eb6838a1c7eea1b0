#!/usr/bin/env bash
# Build the documentation site with warnings as errors: docs/_build/html.
# The experiments run at their documented size (JAXGRID_QUICK=1 bash docs/build.sh: at their
# quick size, each verdict labelled so) and are cached by myst-nb under
# docs/_build/.jupyter_cache, so a rebuild re-executes only changed ones.
# Usage: bash docs/build.sh            (after pip install ".[docs]")
#        JAXGRID_DOCS_EXECUTE=force bash docs/build.sh   (re-execute every notebook)
set -euo pipefail
cd "$(dirname "$0")/.."
sphinx-build -W --keep-going -b html docs docs/_build/html "$@"
# Every experiment page shows its figures (a notebook whose figures did not reach the page,
# e.g. under a non-inline matplotlib backend, would still build).
status=0
for page in docs/_build/html/experiments/*.html; do
    if ! grep -q '<img' "$page"; then
        echo "docs/build.sh: $page shows no figure" >&2
        status=1
    fi
done
exit $status
