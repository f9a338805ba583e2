"""The run folder's lock: one writer at a time (the shards of one split together), a clear
refusal naming the holder, stale locks taken over, released on every way out."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from pipelines.lock import WHOLE, LockSettings, RunLock, RunLocked, conflicts

def _foreign_lock(folder: Path, *, host="elsewhere", pid=12345, age_s=0.0,
                  name=WHOLE, shard=(0, 1)) -> Path:
    path = folder / name
    path.write_text(json.dumps({"host": host, "pid": pid, "process_start": None,
                                "started_at": "2026-01-01T00:00:00+00:00", "shard": list(shard),
                                "command": "physcomp run m.yaml -o out"}))
    then = time.time() - age_s
    os.utime(path, (then, then))
    return path


def test_a_second_writer_is_refused_naming_the_holder_and_the_lock_is_released(tmp_path):
    with RunLock(tmp_path) as held:
        holder = json.loads((tmp_path / WHOLE).read_text())
        assert holder["pid"] == os.getpid() and holder["host"] and holder["started_at"]
        with pytest.raises(RunLocked) as refused:
            RunLock(tmp_path).acquire()
        message = str(refused.value)
        assert "\n" not in message and f"pid {os.getpid()}" in message
        assert f"host {holder['host']}" in message and "--break-lock" in message
        assert held.warnings == []
    assert not (tmp_path / WHOLE).exists()
    with RunLock(tmp_path):                       # free again
        pass


def test_shards_of_one_split_share_a_folder_and_nothing_else_does(tmp_path):
    assert not conflicts((0, 2), (1, 2))
    assert conflicts((0, 2), (0, 2)) and conflicts((0, 2), (0, 3)) and conflicts((0, 1), (1, 2))
    with RunLock(tmp_path, (0, 2)), RunLock(tmp_path, (1, 2)):
        for other in ((0, 1), (0, 2), (2, 3)):
            with pytest.raises(RunLocked, match="shard [01]/2"):
                RunLock(tmp_path, other).acquire()
        assert sorted(p.name for p in tmp_path.iterdir()) == ["run-shard-0-of-2.lock",
                                                             "run-shard-1-of-2.lock"]
    assert list(tmp_path.iterdir()) == []


def test_stale_locks_are_taken_over_with_a_warning(tmp_path):
    import platform

    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    # Same host, the holder's process is gone: taken over at once.
    _foreign_lock(tmp_path, host=platform.node(), pid=dead.pid)
    with RunLock(tmp_path) as lock:
        assert json.loads((tmp_path / WHOLE).read_text())["pid"] == os.getpid()
    assert len(lock.warnings) == 1 and f"process {dead.pid} is gone" in lock.warnings[0]
    # Another host: held while it is refreshed, taken over once older than stale_after_s.
    settings = LockSettings(heartbeat_s=1.0, stale_after_s=60.0)
    _foreign_lock(tmp_path, age_s=30.0)
    with pytest.raises(RunLocked, match="on host elsewhere, pid 12345"):
        RunLock(tmp_path, settings=settings).acquire()
    _foreign_lock(tmp_path, age_s=120.0)
    with RunLock(tmp_path, settings=settings) as lock:
        pass
    assert "not refreshed for 120 s" in lock.warnings[0]
    # --break-lock takes over a live one.
    _foreign_lock(tmp_path, age_s=0.0)
    with RunLock(tmp_path, break_lock=True) as lock:
        pass
    assert "--break-lock" in lock.warnings[0] and list(tmp_path.iterdir()) == []


def test_the_holder_refreshes_its_lock(tmp_path):
    with RunLock(tmp_path, settings=LockSettings(heartbeat_s=0.05, stale_after_s=60.0)):
        os.utime(tmp_path / WHOLE, (0, 0))
        deadline = time.monotonic() + 10
        while (tmp_path / WHOLE).stat().st_mtime == 0:
            assert time.monotonic() < deadline, "no heartbeat"
            time.sleep(0.02)


def test_released_on_error_and_keyboard_interrupt(tmp_path):
    for exc in (RuntimeError("boom"), KeyboardInterrupt()):
        with pytest.raises(type(exc)):
            with RunLock(tmp_path):
                raise exc
        assert not (tmp_path / WHOLE).exists()


def test_a_concurrent_second_run_is_refused_and_sigterm_releases(tmp_path, monkeypatch):
    """Two processes: a slow stand-in run holds the folder; `physcomp run` into it is refused
    with one line naming the holder, exit code 1; SIGTERM ends the holder and frees it."""
    from typer.testing import CliRunner

    import pipelines.config
    import pipelines.stages
    from physcomp_cli.app import app
    from pipeline_standins import (STAGES, StandinSettings, reaped, standin_process, terminate,
                                   wait_for, write_dataset)

    manifest = write_dataset(tmp_path / "data", n=4)
    out = tmp_path / "out"
    with reaped(standin_process(manifest, out, 2.0)) as holder:
        wait_for(out / WHOLE, holder)
        monkeypatch.setattr(pipelines.stages, "STAGES", STAGES)
        monkeypatch.setattr(pipelines.config, "load_settings",
                            lambda profile=None, overrides=None: StandinSettings())
        second = CliRunner().invoke(app, ["run", str(manifest), "-o", str(out)])
        assert second.exit_code == 1, second.output
        lines = second.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"error: {out}: locked by"), lines
        assert f"pid {holder.pid}" in lines[0]
        assert holder.poll() is None                       # the holder runs on undisturbed
        assert terminate(holder) == 128 + signal.SIGTERM
    assert not (out / WHOLE).exists()
    again = CliRunner().invoke(app, ["run", str(manifest), "-o", str(out)])
    assert again.exit_code == 0, again.output


def test_a_run_interrupted_by_ctrl_c_releases_its_folder(tmp_path):
    import dataclasses

    from pipeline_standins import STAGES, StandinSettings, write_dataset
    from pipelines.manifest import load_manifest
    from pipelines.runner import run_manifest

    def interrupted(call):
        raise KeyboardInterrupt

    stages = (STAGES[0], dataclasses.replace(STAGES[1], func=interrupted), STAGES[2])
    manifest = load_manifest(write_dataset(tmp_path / "data", n=2))
    with pytest.raises(KeyboardInterrupt):
        run_manifest(manifest, tmp_path / "out", StandinSettings(), stages=stages)
    assert not (tmp_path / "out" / WHOLE).exists()
    assert run_manifest(manifest, tmp_path / "out", StandinSettings(), stages=STAGES).failed == []
