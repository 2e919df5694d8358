"""``python3 -m quad_mrp_control.launch``: the entry point of the process orchestrator
(:mod:`quad_mrp_control.tools.orchestrator`, the ``quad_mrp_launch`` executable), kept
under the name users' scripts and the README call."""

import sys

from .tools.orchestrator import main

if __name__ == "__main__":
    sys.exit(main())
