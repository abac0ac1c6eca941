"""A screenshot of the live viewer: `swarm up --viewer web`, Chromium (software rendering)
under Xvfb opened on the address it prints, the screen grabbed once the run is well under
way. Needs `chromium`, `Xvfb` and ImageMagick's `import` (apt-get install chromium xvfb
imagemagick); the README's picture is made with it:

    python benchmarks/viewer_screenshot.py --robots 40 --steps 60 --at 40 -o docs/img/viewer.png

Every process it starts is stopped at the end, whatever happens.
"""
from __future__ import annotations

import argparse
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

DISPLAY = ":97"
STEP = re.compile(r"step (\d+)/(\d+)")


def _need(*tools: str) -> None:
    missing = [t for t in tools if shutil.which(t) is None]
    if missing:
        sys.exit(f"viewer_screenshot: needs {', '.join(missing)} "
                 f"(apt-get install chromium xvfb imagemagick)")


def _stop(proc: subprocess.Popen[bytes] | None) -> None:
    if proc is None or proc.poll() is not None:
        return
    try:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout=10)
    except (ProcessLookupError, subprocess.TimeoutExpired):
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.wait()


def xvfb_argv(w: int, h: int) -> list[str]:
    """Xvfb on DISPLAY, one screen of w x h pixels."""
    return ["Xvfb", DISPLAY, "-screen", "0", f"{w}x{h}x24"]


def browser_argv(url: str, w: int, h: int, profile: Path) -> list[str]:
    """Chromium as one app window on `url`, rendering WebGL2 in software (no GPU)."""
    return ["env", f"DISPLAY={DISPLAY}", "chromium", "--no-sandbox", "--use-angle=swiftshader",
            "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist",  # WebGL2, no GPU
            "--no-first-run", "--test-type",  # no banner about --no-sandbox
            f"--window-size={w},{h}", "--window-position=0,0",
            f"--user-data-dir={profile}", f"--app={url}"]


def open_browser(text: str, w: int, h: int, work: Path) -> tuple[str, subprocess.Popen[bytes]] | None:
    """Once `swarm up`'s log `text` prints the viewer's address: (it, Chromium opened on it
    with its profile in `work`); None before."""
    m = re.search(r"opens at (\S+)", text)
    if m is None:
        return None
    browser = subprocess.Popen(browser_argv(m.group(1), w, h, work / "chromium"),
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                               start_new_session=True)
    return m.group(1), browser


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--robots", type=int, default=40)
    ap.add_argument("--steps", type=int, default=60)
    ap.add_argument("--at", type=int, default=40, help="grab the screen at this step")
    ap.add_argument("--settle", type=float, default=8.0,
                    help="seconds for the browser to catch up before the grab")
    ap.add_argument("--size", default="1600,900", help="the browser window, pixels")
    ap.add_argument("--port", type=int, default=7491, help="the run's router port")
    ap.add_argument("--web-port", type=int, default=9091)
    ap.add_argument("-o", "--output", default="viewer.png")
    args = ap.parse_args()
    _need("chromium", "Xvfb", "import")
    work = Path(tempfile.mkdtemp(prefix="viewer-shot-"))
    xvfb = browser = up = None
    try:
        w, h = (int(v) for v in args.size.split(","))
        xvfb = subprocess.Popen(xvfb_argv(w, h), stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL, start_new_session=True)
        err = open(work / "up.err", "w+b")  # noqa: SIM115 (read while it runs)
        up = subprocess.Popen([sys.executable, "-m", "swarm.cli", "up", "--robots",
                               str(args.robots), "--steps", str(args.steps), "--viewer",
                               "web", "--web-port", str(args.web_port), "--port",
                               str(args.port), "--pace", "1", "--run-dir", str(work / "run")],
                              stdout=subprocess.DEVNULL, stderr=err, start_new_session=True)
        url, step = None, -1
        while up.poll() is None and step < args.at:
            time.sleep(0.5)
            text = (work / "up.err").read_text(errors="replace")
            if url is None and (opened := open_browser(text, w, h, work)) is not None:
                url, browser = opened
            steps = STEP.findall(text)
            if steps:
                step = int(steps[-1][0])
        if url is None or step < args.at:
            print((work / "up.err").read_text(errors="replace"), file=sys.stderr)
            sys.exit("viewer_screenshot: the run ended before the step to grab")
        time.sleep(args.settle)
        out = Path(args.output)
        subprocess.run(["import", "-display", DISPLAY, "-window", "root", str(out)], check=True)
        print(f"wrote {out} at step {step} of {args.steps} ({url})")
        return 0
    finally:
        for proc in (browser, up, xvfb):
            _stop(proc)
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
