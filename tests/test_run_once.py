"""conftest.run_once, the guard of the tests that start launchers (torchrun, Ray): a hung run is killed with every
process it started, even one in a session of its own that holds the run's pipes (as torchrun's ranks do)."""

import os
import sys
import time

import psutil
from conftest import run_once

# a run that starts a process in its own session, which inherits the pipes, then hangs; the child's pid goes to stdout
HANGS = ("import subprocess, sys, time; child = subprocess.Popen([sys.executable, '-c', 'import time; "
         "time.sleep(300)'], start_new_session=True); print(child.pid, flush=True); sys.stderr.write('started\\n'); "
         "sys.stderr.flush(); time.sleep(300)")  # fmt: skip


def test_a_hung_run_is_killed_with_a_child_in_its_own_session(tmp_path):
    begin = time.monotonic()
    result = run_once([sys.executable, "-c", HANGS], dict(os.environ), timeout=5)
    assert isinstance(result, str) and "started" in result  # its stderr, read once nothing held the pipes
    assert time.monotonic() - begin < 20  # not the 30 s of a pipe read that waits on a survivor
    survivors = [p for p in psutil.process_iter(["cmdline"]) if "time.sleep(300)" in " ".join(p.info["cmdline"] or [])
                 and p.pid != os.getpid()]  # fmt: skip
    assert not [p for p in survivors if p.status() != psutil.STATUS_ZOMBIE], survivors


def test_a_run_that_ends_gives_its_output():
    result = run_once([sys.executable, "-c", "print('done')"], dict(os.environ), timeout=30)
    assert result.returncode == 0 and result.stdout == "done\n"
