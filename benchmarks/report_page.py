"""report.html of sweeps/turbulence.toml at full size (1000 scenarios, docs/model.md §23): its size
against html.SIZE_BUDGET_MB, the seconds to build it from the output directory, and the seconds headless
Chromium takes to open it (navigation until every figure is drawn and the glue attached), three
times. Runs the sweep first when DIR holds none (about 90 s on 2 cores). Saves the first screen as
docs/report.png (the README shows it). Writes benchmarks/REPORT_PAGE.md.

    python benchmarks/report_page.py [DIR]      # DIR default: runs/turbulence
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import time
from pathlib import Path

from playwright.sync_api import sync_playwright

from balloonjax import api
from balloonjax.io import html

HERE = Path(__file__).parent
ROOT = HERE.parent


def main(out: Path) -> None:
    if not (out / "results.nc").is_file():
        subprocess.run(
            [
                sys.executable,
                "-m",
                "balloonjax.cli",
                "sweep",
                str(ROOT / "sweeps/turbulence.toml"),
                "--out",
                str(out),
                "--no-progress",
                "--no-report",
            ],
            check=True,
        )
    t0 = time.perf_counter()
    page = api.write_report(out)
    build_s = time.perf_counter() - t0
    size_mb = page.stat().st_size / 1e6
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    opens = []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium, args=list(html.CHROMIUM_FLAGS))
        for k in range(3):
            tab = browser.new_page(viewport={"width": 1300, "height": 1000})
            t0 = time.perf_counter()
            tab.goto(page.resolve().as_uri(), wait_until="load")
            tab.wait_for_function("document.body.dataset.ready === '1'", timeout=60_000)
            opens.append(time.perf_counter() - t0)
            if k == 0:
                tab.screenshot(path=str(ROOT / "docs" / "report.png"))
            tab.close()
        version = browser.version
        browser.close()
    lines = [
        "# report.html of sweeps/turbulence.toml (1000 scenarios)",
        "",
        "`python benchmarks/report_page.py`: the page built from the sweep's output directory and opened in",
        f"headless Chromium {version} (navigation until every figure is drawn), 2 cores, one process.",
        "",
        "| quantity | value |",
        "|---|---|",
        f"| size | {size_mb:.2f} MB (budget {html.SIZE_BUDGET_MB} MB; Plotly's script 4.7 MB of it) |",
        f"| build (`balloonjax report`, from the files) | {build_s:.2f} s |",
        f"| open in Chromium, 3 times | {', '.join(f'{s:.2f}' for s in opens)} s |",
        "",
    ]
    (HERE / "REPORT_PAGE.md").write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "runs" / "turbulence")
