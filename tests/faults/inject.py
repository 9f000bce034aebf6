"""`python inject.py FAULT -- ARGS`: `taichi-dem ARGS` (as `python -m taichi_dem`) that kills itself with
SIGKILL at a chosen point, the way a power cut or the OOM killer ends a process: nothing is flushed,
no handler runs.

FAULT is one of
    step:K            at the first stop of the host loop at or after step K, before anything of
                      that stop is recorded (the rows since the last checkpoint are lost);
    rename:NAME:N     at the N-th atomic write of a file named NAME (1 = the first), after its
                      temporary file is written and synced, before it is renamed into place.
"""

import os
import runpy
import signal
import sys


def kill():
    os.kill(os.getpid(), signal.SIGKILL)


def at_step(step):
    from taichi_dem.run import recorder

    after_steps = recorder.Recorder.after_steps

    def killing(self, done):
        if done >= step:
            kill()
        after_steps(self, done)

    recorder.Recorder.after_steps = killing


def at_rename(name, count):
    seen = [0]

    def hook(event, args):
        # os.replace raises the "os.rename" audit event with (src, dst, src_dir_fd, dst_dir_fd)
        if event == "os.rename" and os.path.basename(os.fsdecode(args[1])) == name:
            seen[0] += 1
            if seen[0] == count:
                kill()

    sys.addaudithook(hook)


def main():
    fault, separator, *argv = sys.argv[1:]
    assert separator == "--", __doc__
    kind, _, where = fault.partition(":")
    if kind == "step":
        at_step(int(where))
    elif kind == "rename":
        name, count = where.rsplit(":", 1)
        at_rename(name, int(count))
    else:
        raise SystemExit(f"unknown fault {fault!r}\n{__doc__}")
    sys.argv = ["taichi-dem", *argv]
    runpy.run_module("taichi_dem", run_name="__main__", alter_sys=True)


if __name__ == "__main__":
    main()
