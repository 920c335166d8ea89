"""``python -m bladeseg``: the ``bladeseg`` command."""
import sys

from bladeseg.cli import main

if __name__ == "__main__":
    sys.exit(main())
