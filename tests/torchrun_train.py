"""`lerobot-train` for torchrun (tests/test_lerobot_train.py), each rank ending with `os._exit(0)` once LeRobot's own
`main` has returned: training and the checkpoint are LeRobot's, only the interpreter's teardown is skipped.

Why: LeRobot 0.6.1 never destroys its gloo process group. At exit, a rank whose peer has already gone can block for
good in ProcessGroupGloo's destructor (seen in one of three suite runs under pytest-xdist: rank 1 had written the
checkpoint and hung joining gloo's threads, until the test's 600 s timeout). A failed `main` still raises here.
"""

import os
import sys

from lerobot.scripts.lerobot_train import main

if __name__ == "__main__":
    main()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)
