"""The mesher's child process: errors, time and memory limits, and no orphan after a SIGKILL."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import trimesh

from physcomp.errors import MeshingError
from physcomp.mesh.child import run_task
from physcomp.mesh.tetrahedralize import load_profile, mesher_options

ROOT = Path(__file__).resolve().parents[2]
SLOW_FTETWILD = dict(edge_length_fac=0.01, epsilon=2e-4, stop_energy=10.0, num_opt_iter=80,
                     coarsen=False, num_threads=1, quiet=True, max_faces=100_000)


def sphere(subdivisions=4):
    s = trimesh.creation.icosphere(subdivisions)
    return {"vertices": np.asarray(s.vertices), "faces": np.asarray(s.faces)}


def test_a_task_runs_and_reports_its_cost():
    arrays = sphere(2)
    options = mesher_options("gmsh", load_profile("fast"), arrays["vertices"], 1)
    out = run_task("gmsh", arrays, options, time_limit_s=120, memory_limit_gb=8)
    assert out.arrays["tets"].shape[1] == 4 and len(out.arrays["tets"]) > 10
    assert out.info["route"] == "direct"
    assert out.cpu_s > 0 and out.wall_s > 0


def test_time_limit_kills_the_task():
    t0 = time.perf_counter()
    with pytest.raises(MeshingError, match="time limit of 0.5 s"):
        run_task("ftetwild", sphere(5), SLOW_FTETWILD, time_limit_s=0.5, memory_limit_gb=0)
    assert time.perf_counter() - t0 < 30


def test_memory_limit_fails_the_task_instead_of_growing():
    # 1 GiB of address space is too little for importing and running the mesher
    with pytest.raises(MeshingError):
        run_task("ftetwild", sphere(5), SLOW_FTETWILD, time_limit_s=120, memory_limit_gb=1.0)


def _children(pid):
    """Pids of the processes whose parent is ``pid`` (from /proc)."""
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except (OSError, IndexError):
                continue
            if int(fields[1]) == pid:
                out.append(int(entry.name))
    return out


def _alive(pid):
    """A process that exists and is not a zombie."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


PARENT = """
import numpy as np, trimesh
from physcomp.mesh.child import run_task
s = trimesh.creation.icosphere(5)
run_task("ftetwild", {"vertices": np.asarray(s.vertices), "faces": np.asarray(s.faces)},
         %r, time_limit_s=600, memory_limit_gb=0)
""" % SLOW_FTETWILD


def test_sigkill_of_the_parent_leaves_no_orphan_mesher():
    parent = subprocess.Popen([sys.executable, "-c", PARENT], cwd=ROOT,
                              env={**os.environ, "PYTHONPATH": str(ROOT)})
    try:
        deadline, children = time.monotonic() + 60, []
        while not children and time.monotonic() < deadline and parent.poll() is None:
            time.sleep(0.2)
            children = _children(parent.pid)
        assert children, "the parent never started its mesher"
        child = children[0]
        assert "physcomp.mesh.child" in Path(f"/proc/{child}/cmdline").read_text()
        time.sleep(1.0)  # the child is now meshing
        assert _alive(child)
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait()
        deadline = time.monotonic() + 10
        while _alive(child) and time.monotonic() < deadline:
            time.sleep(0.1)
        orphan = _alive(child)
        if orphan:
            os.kill(child, signal.SIGKILL)  # do not leave it running when the test fails
        assert not orphan, "the mesher outlived its killed parent"
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait()
