"""``warpscrew -q run`` is quiet like ``run --quiet``: no progress bar on stderr, and the
summary names the recording as --record gave it."""

from __future__ import annotations

import os
import subprocess
import sys


def _run_cli(args, cwd):
    return subprocess.run(
        [sys.executable, "-m", "warpscrew.cli", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=600,
        env=dict(os.environ),
    )


def test_global_q_drops_the_progress_bar(tmp_path):
    # the drop scene: one sphere, a few hundred steps
    proc = _run_cli(["-q", "run", "drop", "--duration", "0.01", "--record", "d.rrd"], tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "step/s" not in proc.stderr and "%|" not in proc.stderr
    lines = dict(
        line.split(None, 1) for line in proc.stdout.splitlines() if line.startswith("recording")
    )
    assert lines["recording"].strip() == "d.rrd"
    assert (tmp_path / "d.rrd").is_file()
