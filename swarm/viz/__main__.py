"""`python -m swarm.viz`: the Rerun bridge (what `swarm viz` and `swarm up` run)."""
from __future__ import annotations

import sys

from swarm.viz.cli import main

if __name__ == "__main__":
    sys.exit(main())
