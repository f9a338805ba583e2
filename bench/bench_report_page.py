"""A run's report page in headless Chromium: does every picture load, and what does it look like?

    python bench/bench_report_page.py OUT [--png PATH] [--width PX] [--phone]

Opens OUT/report.html (written by ``physcomp run`` and ``physcomp report``) in headless
Chromium (pipelines.browser; ``apt-get install chromium``), prints how many images loaded, which
did not and which resources came from anywhere but the local files (must be none), then takes a
screenshot of the whole page (its full height) at the width given (default 1280 px; ``--phone``:
390 px) to PATH (default OUT/report.png).  Exits 1 where an image is missing, something remote
was loaded or the page did not render; 2 where no Chromium is installed.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pipelines.browser import check_page, find_chromium, screenshot

#: Width of a phone-sized window [px] (--phone).
PHONE_WIDTH = 390


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, help="the run or report folder holding report.html")
    parser.add_argument("--png", type=Path, default=None, help="screenshot path")
    parser.add_argument("--width", type=int, default=1280, help="window width [px]")
    parser.add_argument("--phone", action="store_true", help=f"a {PHONE_WIDTH} px wide window")
    args = parser.parse_args(argv)
    page = args.out / "report.html"
    if not page.is_file():
        print(f"{page}: no such file (run `physcomp report {args.out}`)")
        return 1
    chromium = find_chromium()
    if chromium is None:
        print("no Chromium installed (apt-get install chromium)")
        return 2
    width = PHONE_WIDTH if args.phone else args.width
    seen = check_page(page, chromium, width)
    print(f"{page}: {seen['images']} images, {len(seen['broken'])} missing "
          f"{seen['broken'] or ''}, {len(seen['remote'])} remote resources {seen['remote'] or ''}, "
          f"height {seen['height']} px at width {width} px")
    png = screenshot(page, args.png or args.out / "report.png", chromium, width, seen["height"])
    print(f"screenshot: {png}")
    return 1 if seen["broken"] or seen["remote"] else 0


if __name__ == "__main__":
    sys.exit(main())
