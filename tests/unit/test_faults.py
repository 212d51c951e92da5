"""Faults lose nothing: each fault is done for real, to a `warpscrew run` in a subprocess.

* SIGINT, SIGTERM and SIGKILL during a recorded run: the ``.rrd`` opens (Rerun's reader, and
  ``rerun rrd verify`` where the run could close it) and holds every frame up to the last one
  flushed, each exactly once, in order.
* SIGKILL in the middle of a real checkpoint write (half the archive in ``PATH.tmp``, or all
  of it synced but not yet renamed): the previous checkpoint still loads and resumes.
* A full disk (``/dev/full``; the file-size limit, RLIMIT_FSIZE, reached mid-run) or a
  read-only folder under the recording or the checkpoint: one line on stderr, exit status 2,
  and what was written before (frames, the previous checkpoint) is all still there.

The fault points are made deterministic by a wrapper script (``_WRAPPER``) that the test runs
in the subprocess: it patches the write path of that process only (nothing in warpscrew has a
test switch) and prints ``FLUSHED <frame>`` after each frame the recorder has flushed.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from test_cli_errors import tiny_scene

import warpscrew as ws
from warpscrew.recording import read_entity

PY = sys.executable
RERUN = shutil.which("rerun", path=str(Path(PY).parent)) or shutil.which("rerun")

_WRAPPER = """
import os, resource, signal, sys
import numpy as np
import warpscrew.checkpoint as ckpt
import warpscrew.recording as recording
from warpscrew.cli import main

mode = sys.argv[1]
log_frame = recording.RerunRecorder.log_frame


def logged(self, **kwargs):
    log_frame(self, **kwargs)
    # the recorder flushes every frame (flush_every=1): this frame is in the file now
    print("FLUSHED", kwargs["frame"], flush=True)
    if mode == "limit-record" and kwargs["frame"] == 3:
        # the file may grow by less than one more frame (RLIMIT_FSIZE: writes past it fail)
        size = os.path.getsize(self.path)
        resource.setrlimit(resource.RLIMIT_FSIZE, (size + 64, resource.RLIM_INFINITY))


recording.RerunRecorder.log_frame = logged
saves = [0]
savez = np.savez
replace = os.replace
save = ckpt.save


def patched_savez(f, **arrays):
    saves[0] += 1
    if mode == "kill-mid-data" and saves[0] == 2:
        import io

        blob = io.BytesIO()
        savez(blob, **arrays)
        data = blob.getvalue()
        f.write(data[: len(data) // 2])  # half the archive in PATH.tmp
        f.flush()
        os.fsync(f.fileno())
        print("KILLING mid-data", len(data) // 2, "of", len(data), flush=True)
        os.kill(os.getpid(), signal.SIGKILL)
    savez(f, **arrays)


def patched_replace(src, dst):
    if mode == "kill-before-rename" and str(src).endswith(".tmp") and saves[0] == 2:
        print("KILLING before-rename", flush=True)
        os.kill(os.getpid(), signal.SIGKILL)  # PATH.tmp complete and synced
    replace(src, dst)


def patched_save(sim, path):
    save(sim, path)
    print("CHECKPOINT", sim.step_count, flush=True)
    if mode == "limit-checkpoint":
        # the next checkpoint (the same size) cannot be written: half the file fits
        limit = os.path.getsize(path) // 2
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, resource.RLIM_INFINITY))


np.savez = patched_savez
os.replace = patched_replace
ckpt.save = patched_save
sys.exit(main(sys.argv[2:]))
"""


def start(tmp_path: Path, mode: str, *args: str) -> subprocess.Popen:
    """``warpscrew run`` through the wrapper (``mode`` names the fault point)."""
    wrapper = tmp_path / "wrapper.py"
    wrapper.write_text(textwrap.dedent(_WRAPPER))
    return subprocess.Popen(
        [PY, str(wrapper), mode, "run", *args, "--quiet"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
    )


def finish(proc: subprocess.Popen, timeout: float = 300) -> tuple[str, str]:
    try:
        out, err = proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
    return out, err


def wait_for(proc: subprocess.Popen, word: str, count: int, timeout: float = 240) -> list[str]:
    """Read the child's stdout until ``count`` lines start with ``word``."""
    seen: list[str] = []
    deadline = time.monotonic() + timeout
    while len(seen) < count:
        line = proc.stdout.readline()
        assert line or proc.poll() is None, ("the run ended early", seen, proc.stderr.read())
        assert time.monotonic() < deadline, f"no {count} {word} lines in {timeout} s: {seen}"
        if line.startswith(word):
            seen.append(line.split()[1])
    return seen


def our_lines(err: str) -> list[str]:
    """stderr without Warp's own start-up notices."""
    return [ln for ln in err.splitlines() if ln.strip() and not ln.startswith("Warp ")]


def recorded_frames(path: Path) -> list[int]:
    frames, _, positions = read_entity(path, "world/particles", "Points3D:positions")
    assert all(len(p) == 12 for p in positions)  # every frame whole: the scene's 12 spheres
    return frames.tolist()


@pytest.mark.parametrize(
    "sig, status",
    [(signal.SIGINT, 130), (signal.SIGTERM, 143), (signal.SIGKILL, -9)],
    ids=["SIGINT", "SIGTERM", "SIGKILL"],
)
def test_a_signal_keeps_every_flushed_frame(tmp_path, sig, status):
    scene = tiny_scene(tmp_path, duration=5.0)  # far longer than it is let run
    rrd, ckpt = tmp_path / "run.rrd", tmp_path / "run.ckpt"
    proc = start(tmp_path, "plain", str(scene), "--record", str(rrd), "--checkpoint", str(ckpt))
    flushed = wait_for(proc, "FLUSHED", 6)
    os.kill(proc.pid, sig)
    out, err = finish(proc)
    assert proc.returncode == status, err
    last = max(
        [int(f) for f in flushed]
        + [int(ln.split()[1]) for ln in out.splitlines() if ln.startswith("FLUSHED")]
    )
    frames = recorded_frames(rrd)
    if sig == signal.SIGKILL:
        # nothing ran after the kill: every frame reported flushed is there, in order, once,
        # and at most the frame being logged at the kill besides
        assert frames[: last + 1] == list(range(last + 1)), frames
        assert frames == list(range(len(frames))) and len(frames) <= last + 2, frames
        return
    # SIGINT, SIGTERM: the run finished its step, checkpointed and closed the file (footer)
    assert frames == list(range(last + 1)), frames
    sim = ws.Simulation.resume(str(ckpt))
    assert len(sim.results["time"]) == len(frames)  # the frames of the run, every one
    if RERUN:
        verify = subprocess.run([RERUN, "rrd", "verify", str(rrd)], capture_output=True, text=True)
        assert verify.returncode == 0, verify.stderr


@pytest.mark.parametrize("point", ["kill-mid-data", "kill-before-rename"])
def test_kill_9_in_a_checkpoint_write_keeps_the_previous_checkpoint(tmp_path, point):
    scene = tiny_scene(tmp_path, duration=5.0)
    ckpt = tmp_path / "run.ckpt"
    args = [str(scene), "--checkpoint", str(ckpt), "--checkpoint-every", "0.002"]
    proc = start(tmp_path, point, *args)
    out, err = finish(proc)
    assert proc.returncode == -signal.SIGKILL, (out, err)
    assert f"KILLING {point[5:]}" in out
    written = [int(ln.split()[1]) for ln in out.splitlines() if ln.startswith("CHECKPOINT")]
    assert len(written) == 1  # the first checkpoint completed, the second was killed
    tmp = Path(str(ckpt) + ".tmp")
    assert tmp.is_file()  # the killed write's partial (or unrenamed) file, beside the old one
    sim = ws.Simulation.resume(str(ckpt))  # the previous checkpoint loads
    assert sim.step_count == written[0]
    # and a resumed run continues from it, writing its own checkpoints again
    rc = subprocess.run(
        [
            PY,
            "-m",
            "warpscrew.cli",
            "run",
            "--resume",
            str(ckpt),
            "--duration",
            "0.002",
            "--checkpoint-every",
            "0.002",
            "--quiet",
        ],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert rc.returncode == 0, rc.stderr
    assert ws.Simulation.resume(str(ckpt)).step_count > written[0]
    assert not tmp.exists()  # the next write replaced it


def test_a_recording_on_a_full_disk_is_one_line(tmp_path):
    # /dev/full: every write fails with ENOSPC, found when the file's header is written,
    # before any step
    scene = tiny_scene(tmp_path)
    full = tmp_path / "full.rrd"
    full.symlink_to("/dev/full")
    proc = start(tmp_path, "plain", str(scene), "--record", str(full))
    out, err = finish(proc)
    assert proc.returncode == 2, err
    lines = our_lines(err)
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("warpscrew: error: recording") and "No space left" in lines[0]
    assert "FLUSHED" not in out


def test_a_recording_past_the_file_size_limit_keeps_its_frames(tmp_path):
    # RLIMIT_FSIZE reached mid-run (after frame 3): the flush of frame 4 fails, the run stops
    # with one line, and frames 0-3 are in the file, readable
    scene = tiny_scene(tmp_path, duration=5.0)
    rrd = tmp_path / "run.rrd"
    proc = start(tmp_path, "limit-record", str(scene), "--record", str(rrd))
    out, err = finish(proc)
    assert proc.returncode == 2, err
    lines = our_lines(err)
    assert len(lines) == 1 and "Traceback" not in err, err
    assert "recording" in lines[0] and "File too large" in lines[0]
    assert "holds the 4 frames flushed before" in lines[0]
    flushed = [int(ln.split()[1]) for ln in out.splitlines() if ln.startswith("FLUSHED")]
    assert flushed == [0, 1, 2, 3]
    assert recorded_frames(rrd) == [0, 1, 2, 3]


def test_a_checkpoint_past_the_file_size_limit_keeps_the_previous(tmp_path):
    scene = tiny_scene(tmp_path, duration=5.0)
    ckpt = tmp_path / "run.ckpt"
    args = [str(scene), "--checkpoint", str(ckpt), "--checkpoint-every", "0.002"]
    proc = start(tmp_path, "limit-checkpoint", *args)
    out, err = finish(proc)
    assert proc.returncode == 2, err
    lines = our_lines(err)
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith(f"warpscrew: error: checkpoint {ckpt}: cannot write")
    assert "File too large" in lines[0]
    written = [int(ln.split()[1]) for ln in out.splitlines() if ln.startswith("CHECKPOINT")]
    assert len(written) == 1
    assert ws.Simulation.resume(str(ckpt)).step_count == written[0]  # the previous one loads
    assert not Path(str(ckpt) + ".tmp").exists()  # the failed write left nothing behind


def _read_only_folder(tmp_path: Path) -> Path:
    """A folder this process cannot create files in: a chmod 555 folder, or for root (whom
    permissions do not stop) /sys, where the kernel refuses new files."""
    if os.geteuid() != 0:
        folder = tmp_path / "ro"
        folder.mkdir()
        return folder
    folder = Path("/sys")
    try:
        (folder / "warpscrew-probe").touch()
    except OSError:
        return folder
    pytest.skip("no folder here refuses root's writes")


def test_a_read_only_folder_is_one_line_and_loses_nothing(tmp_path):
    scene = tiny_scene(tmp_path)
    folder = _read_only_folder(tmp_path)
    # what was written before into that folder (where it can be chmod'ed): kept
    kept = {}
    if os.geteuid() != 0:
        sim = ws.Simulation(ws.load_scene(str(scene)))
        sim.step(10)
        sim.save_checkpoint(str(folder / "run.ckpt"))
        (folder / "run.rrd").write_bytes(b"earlier recording")
        kept = {p.name: p.read_bytes() for p in folder.iterdir()}
        folder.chmod(0o555)
    try:
        for args in (
            ["--record", str(folder / "run.rrd")],
            ["--checkpoint", str(folder / "run.ckpt"), "--checkpoint-every", "0.002"],
        ):
            proc = start(tmp_path, "plain", str(scene), *args)
            out, err = finish(proc)
            assert proc.returncode == 2, err
            lines = our_lines(err)
            assert len(lines) == 1 and "Traceback" not in err, err
            assert lines[0].startswith("warpscrew: error: ")
            assert str(folder) in lines[0]
    finally:
        if os.geteuid() != 0:
            folder.chmod(0o755)
    if kept:  # the earlier checkpoint and recording, byte for byte; the checkpoint loads
        assert {p.name: p.read_bytes() for p in folder.iterdir()} == kept
        assert ws.Simulation.resume(str(folder / "run.ckpt")).step_count == 10
