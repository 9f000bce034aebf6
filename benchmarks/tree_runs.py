"""Running a child of another taichi-dem source tree (a git worktree, say) from the benchmarks that
compare two trees: the child runs with that tree first on the import path, in that tree, and its
result is the JSON after `RESULT ` on the line it prints."""

import json
import os
import subprocess
import sys


def run_in_tree(tree, command):
    """The child's RESULT as a dict; the child's failure ends this process with its stderr."""
    env = dict(os.environ, PYTHONPATH=os.path.abspath(tree), TI_SKIP_VERSION_CHECK="ON")
    done = subprocess.run([sys.executable, *command], capture_output=True, text=True, env=env, cwd=tree)
    lines = [line for line in done.stdout.splitlines() if line.startswith("RESULT ")]
    if done.returncode != 0 or not lines:
        sys.exit(f"the run in {tree} failed:\n{done.stderr[-2000:]}")
    return json.loads(lines[0][len("RESULT "):])
