"""What several test modules share: running the command line and checking its errors."""

import subprocess
import sys


def kapka_cli(*args, cwd=None):
    """``python -m kapka ARGS`` in ``cwd``, its output captured."""
    return subprocess.run(
        [sys.executable, "-m", "kapka", *args], capture_output=True, text=True, cwd=cwd, timeout=300
    )


def assert_one_line_error(result, *fragments):
    """A failed command that printed one ``kapka: error:`` line holding every fragment."""
    assert result.returncode != 0
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("kapka: error: ")
    assert "Traceback" not in result.stderr + result.stdout
    for fragment in fragments:
        assert fragment in lines[0]
