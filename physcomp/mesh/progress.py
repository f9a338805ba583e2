"""Progress lines of a mesher task in its child process (physcomp.mesh.child passes them on)."""

from __future__ import annotations

import sys

#: Prefix of the child's progress lines on its stderr.
PROGRESS = "progress: "


def report_progress(message: str) -> None:
    """In the child: one progress line for the parent (``run_task``'s ``progress``)."""
    print(PROGRESS + message, file=sys.stderr, flush=True)
