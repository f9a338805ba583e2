"""A page checked in a real browser: headless Chromium, offline, for tests and bench scripts.

:func:`check_page` opens a copy of the page with a small check script added (in the same
folder, so relative paths resolve as in the page) and reads back, from the DOM Chromium dumps
after load, how many images loaded (``naturalWidth > 0``), which did not, which resources came
from anywhere but the local files, and the page's height.  :func:`screenshot` takes a PNG of
the page at a window size.  Chromium runs headless with its background networking, component
updates and sync off and a fresh profile folder; nothing here is used by the pipeline itself,
and without Chromium (:func:`find_chromium` None) callers skip.
"""

from __future__ import annotations

import html
import json
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

#: Executable names tried, in order.
CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")
#: Flags of every run: headless, no sandbox (root in containers), nothing from the network.
CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync", "--no-first-run",
                  "--hide-scrollbars", "--allow-file-access-from-files")
#: Virtual time Chromium gives the page to load before dumping or shooting it [ms].
LOAD_BUDGET_MS = 10_000
#: Wall-clock bound on one Chromium run [s].
TIMEOUT_S = 120.0
_MARKER = "physcomp-check"
_CHECK = """<script>window.addEventListener('load', function () {
 var imgs = Array.from(document.images);
 var broken = imgs.filter(function (i) { return !(i.complete && i.naturalWidth > 0); });
 var remote = performance.getEntriesByType('resource').map(function (r) { return r.name; })
   .filter(function (u) { return u.indexOf('file:') !== 0; });
 var out = {images: imgs.length, broken: broken.map(function (i) { return i.getAttribute('src'); }),
            remote: remote, height: document.documentElement.scrollHeight};
 var d = document.createElement('pre'); d.id = '%s'; d.textContent = JSON.stringify(out);
 document.body.appendChild(d);
});</script>""" % _MARKER


def find_chromium() -> str | None:
    """The path of a Chromium executable on PATH, or None."""
    for name in CHROMIUM_NAMES:
        found = shutil.which(name)
        if found:
            return found
    return None


def _run(chromium: str, args: list[str]) -> subprocess.CompletedProcess:
    with tempfile.TemporaryDirectory(prefix="physcomp-chromium-") as profile:
        return subprocess.run([chromium, *CHROMIUM_FLAGS, f"--user-data-dir={profile}",
                               f"--virtual-time-budget={LOAD_BUDGET_MS}", *args],
                              capture_output=True, text=True, timeout=TIMEOUT_S, check=False)


def check_page(page: str | Path, chromium: str, width: int = 1280) -> dict:
    """What the browser made of ``page`` after load: {images, broken (their src), remote
    (resources not from local files), height [px]}.  RuntimeError where the page did not
    render (no check output in the dumped DOM)."""
    page = Path(page).resolve()
    probe = page.with_name(f".{page.stem}.check.html")
    text = page.read_text()
    probe.write_text(text.replace("</body>", _CHECK + "</body>") if "</body>" in text
                     else text + _CHECK)
    try:
        done = _run(chromium, [f"--window-size={width},900", "--dump-dom", probe.as_uri()])
    finally:
        probe.unlink()
    found = re.search(rf'<pre id="{_MARKER}">(.*?)</pre>', done.stdout, re.S)
    if found is None:
        raise RuntimeError(f"{page}: the page did not render in {chromium} "
                           f"(exit {done.returncode}): {done.stderr.strip()[-300:]}")
    return json.loads(html.unescape(found.group(1)))


def screenshot(page: str | Path, png: str | Path, chromium: str, width: int = 1280,
               height: int = 900) -> Path:
    """A PNG of ``page`` in a window of width x height [px]; RuntimeError where none is made."""
    png = Path(png).resolve()
    png.unlink(missing_ok=True)
    done = _run(chromium, [f"--window-size={width},{height}", f"--screenshot={png}",
                           Path(page).resolve().as_uri()])
    if not png.is_file():
        raise RuntimeError(f"{page}: no screenshot from {chromium} (exit {done.returncode}): "
                           f"{done.stderr.strip()[-300:]}")
    return png
