"""``python -m jaxgrid.cli ARGS``: the ``jaxgrid`` command (how :mod:`jaxgrid.launch` starts
the watched child of a run across processes)."""

import sys

from jaxgrid.cli.command import main

if __name__ == "__main__":
    sys.exit(main())
