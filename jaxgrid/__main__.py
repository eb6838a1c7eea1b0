"""``python -m jaxgrid ARGS``: the ``jaxgrid`` command (:func:`jaxgrid.cli.main`)."""

import sys

from jaxgrid.cli import main

if __name__ == "__main__":
    sys.exit(main())
