"""Start-up of the command line (issue 23): ``physcomp --help`` and every ``COMMAND --help``,
and where the e547 ``simulate`` command's time goes around its solve.

    python bench/bench_startup.py [--runs 3] [--fixed]

Every figure is a fresh process of this interpreter (``-m physcomp_cli.app``, as the
``physcomp`` script runs it), its wall time from the parent's clock and its CPU time (user +
system) from ``getrusage``; the runs' figures are printed in order, then their median.  The
simulate runs mark, from the child, the moments its phases end (the same clock as the
parent's): the app imported, the solver stack imported (``pipelines.simulate``: scipy,
CHOLMOD, the compiled loops: ahead of time, else numba), the command's options parsed and its
settings loaded (the work starts: the mesh is read), the first problem set up
(``StaticProblem.create``: the loops' first call, where numba's loads them from its cache), the
solve (``physcomp.fem.simulation.simulate``, from the mesh read:
the problems' set-up and every Newton solve; the time the command prints), the output
written, the interpreter's exit.  ``--fixed`` simulates the reference's glued scene (its
fixed.txt) instead of the default resting one.  It prints which form of the loops ran
(``physcomp.fem.compiled``); where it is numba's, a first run after a change of the kernels
compiles them (numba's cache): run twice.
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
E547 = ROOT.parent / "shared" / "data" / "physcomp_examples" / "e547b70f8bb549e3ad5cea9a4eed800d"
COMMANDS = ("", "tetrahedralize", "simulate", "optimize", "evaluate", "run", "report",
            "tradeoff", "ablation")

#: The simulate command in a child that marks (time.time()) where each phase ends.
_PROBE = """
import json, sys, time
marks = {}
import physcomp_cli.app as cli
marks["app imported"] = time.time()
import pipelines.simulate as stage
marks["solver stack imported"] = time.time()
from physcomp.fem.problem import StaticProblem
read, simulate, create = stage.read_tetmesh, stage.simulate, StaticProblem.create.__func__

def timed_read(*args, **kwargs):
    marks["options parsed, settings loaded"] = time.time()
    return read(*args, **kwargs)

def timed_simulate(*args, **kwargs):
    marks["mesh read"] = time.time()
    try:
        return simulate(*args, **kwargs)
    finally:
        marks["solved"] = time.time()

def timed_create(cls, *args, **kwargs):
    try:
        return create(cls, *args, **kwargs)
    finally:
        marks.setdefault("first problem set up (kernels loaded)", time.time())

stage.read_tetmesh, stage.simulate = timed_read, timed_simulate
StaticProblem.create = classmethod(timed_create)
sys.argv = ["physcomp", *sys.argv[1:]]
try:
    cli.main()
except SystemExit as exc:
    if exc.code:
        raise
marks["written"] = time.time()
print(json.dumps(marks))
"""


def timed(args: list[str]) -> tuple[float, float, str]:
    """(wall [s], CPU [s], stdout) of one child process ``python args``."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.time()
    out = subprocess.run([sys.executable, *args], capture_output=True, text=True, cwd=ROOT,
                         check=True)
    wall = time.time() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, out.stdout


def _row(label: str, values: list[float]) -> str:
    runs = " ".join(f"{v:5.2f}" for v in values)
    return f"{label:<40} {runs}   median {statistics.median(values):5.2f}"


def help_times(runs: int) -> None:
    """Wall and CPU seconds of ``physcomp [COMMAND] --help``."""
    for command in COMMANDS:
        figures = [timed(["-m", "physcomp_cli.app", *command.split(), "--help"])
                   for _ in range(runs)]
        name = f"physcomp {command} --help".replace("  ", " ")
        print(_row(f"{name} wall [s]", [w for w, _, _ in figures]))
        print(_row(f"{name} CPU [s]", [c for _, c, _ in figures]))


def simulate_phases(runs: int, fixed: bool) -> None:
    """The e547 simulate command's phases, from process start [s]."""
    phases: dict[str, list[float]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        args = ["-c", _PROBE, "simulate", str(E547 / "reconstruct_res.veg"), "-o",
                str(Path(tmp) / "static.vtu"), "--E", "5e5", "--nu", "0.45", "--rho", "1000"]
        args += ["--fixed", str(E547 / "fixed.txt")] if fixed else []
        for _ in range(runs):
            start = time.time()
            wall, cpu, stdout = timed(args)
            marks = json.loads(stdout.strip().splitlines()[-1])
            last = start
            for name, moment in sorted(marks.items(), key=lambda item: item[1]):
                phases.setdefault(name, []).append(moment - last)
                last = moment
            phases.setdefault("exited", []).append(start + wall - last)
            phases.setdefault("start to the work (mesh read)", []).append(
                marks["options parsed, settings loaded"] - start)
            phases.setdefault("wall - solve (the printed time)", []).append(
                wall - (marks["solved"] - marks["mesh read"]))
            phases.setdefault("wall", []).append(wall)
            phases.setdefault("CPU", []).append(cpu)
    from physcomp.fem import compiled

    print(f"e547 simulate ({'glued: fixed.txt' if fixed else 'resting'}; the loops "
          f"{compiled.FORM}), seconds per phase (until: ...):")
    for name, values in phases.items():
        print(_row(f"  {name}", values))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--fixed", action="store_true", help="the glued scene (fixed.txt)")
    options = parser.parse_args()
    help_times(options.runs)
    simulate_phases(options.runs, options.fixed)


if __name__ == "__main__":
    main()
