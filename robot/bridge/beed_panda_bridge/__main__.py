"""`python -m beed_panda_bridge`: start the bridge (see `--help`)."""

import sys

from .cli import main

if __name__ == "__main__":
    sys.exit(main())
