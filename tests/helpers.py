"""Shared test helpers (imported by the test modules; pytest puts tests/ on sys.path)."""
import subprocess
import sys


def run_cli(*args):
    """``python -m fprepro ARGS`` in a subprocess: the CompletedProcess with text stdout/stderr."""
    return subprocess.run([sys.executable, "-m", "fprepro", *map(str, args)], capture_output=True, text=True)
