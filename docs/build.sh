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
# The math renders offline: MathJax is the site's own copy (sphinx-mathjax-offline), not
# a CDN's.
if grep -lE '<script[^>]*src="(https?:)?//[^"]*mathjax' -r docs/_build/html --include='*.html' \
        | head -3 | grep .; then
    echo "docs/build.sh: the pages above load MathJax from the network" >&2
    status=1
fi
if [ ! -f docs/_build/html/_static/mathjax/tex-chtml.js ]; then
    echo "docs/build.sh: no local MathJax in docs/_build/html/_static/mathjax" >&2
    status=1
fi
exit $status
