"""The live viewer's lag in a real browser: `swarm up --viewer web`, the Rerun web viewer in
Chromium (software rendering, SwiftShader) under Xvfb, the screen grabbed every few
seconds. On each grab the step the viewer shows (its time box, bottom right, "#123": the
viewer follows the latest step) is read with Tesseract and set against the step the run's
world state (over Zenoh, as every robot hears it) was at just before the grab. Needs `chromium`, `Xvfb`, ImageMagick's `import` and
`convert`, and `tesseract` (apt-get install chromium xvfb imagemagick tesseract-ocr):

    python benchmarks/viewer_lag_browser.py --robots 170 --steps 60 -o OUT.json

It writes OUT.json (the samples, the most steps the viewer was behind, the machine and
the commit) and the last grab beside it (OUT.png). A grab the OCR cannot read is kept
with `shown` null and left out of the lag. Every process it starts is stopped at the end,
whatever happens (docs/runtime.md, "The live viewer").
"""
from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from viewer_lag import _until
from viewer_screenshot import DISPLAY, _need, _stop, open_browser, xvfb_argv

from swarm.protocol import keys
from swarm.protocol.codec import decode
from swarm.protocol.messages import WorldState
from swarm.transport.zenoh import client_session

RUN = "browserlag"
SHOWN = re.compile(r"#\s*(\d+)")


def _ocr(image: Path, crop: str, chars: str | None = None, scale: int = 4) -> str:
    """The one line of text Tesseract reads in the `crop` (ImageMagick geometry) of
    `image`, enlarged `scale` times; `chars`: the only characters it may read."""
    part = image.with_suffix(f".{crop.replace('+', '_')}.png")
    subprocess.run(["convert", str(image), "-crop", crop, "+repage", "-colorspace", "Gray",
                    "-resize", f"{scale * 100}%", str(part)], check=True)
    only = [] if chars is None else ["-c", f"tessedit_char_whitelist={chars}"]
    p = subprocess.run(["tesseract", str(part), "-", "--psm", "7", *only],
                       capture_output=True, text=True, check=False)
    return p.stdout.strip()


def _read(image: Path, w: int, h: int) -> tuple[int | None, str, str]:
    """(the step the viewer shows, the text of its time box, the text of its latency
    note): the time box at the right end of the timeline, the note beside the Rerun menu
    (kept as read, for a person to look at; it is not always shown)."""
    box = _ocr(image, f"80x22+{w - 90}+{h - 26}", "#0123456789")
    note = _ocr(image, "200x26+190+4")
    m = SHOWN.search(box)
    return (int(m.group(1)) if m else None), box, note


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--robots", type=int, default=170)
    ap.add_argument("--steps", type=int, default=60)
    ap.add_argument("--clock", default="lockstep", choices=["lockstep", "realtime"])
    ap.add_argument("--every", type=float, default=5.0, help="seconds between grabs")
    ap.add_argument("--size", default="1600,900", help="the browser window, pixels")
    ap.add_argument("--port", type=int, default=7492, help="the run's router port")
    ap.add_argument("--web-port", type=int, default=9092)
    ap.add_argument("-o", "--output", default="viewer_lag_browser.json")
    args = ap.parse_args()
    _need("chromium", "Xvfb", "import", "convert", "tesseract")
    w, h = (int(v) for v in args.size.split(","))
    out = Path(args.output)
    work = Path(tempfile.mkdtemp(prefix="viewer-lag-"))
    xvfb = browser = up = session = None
    samples: list[dict[str, Any]] = []
    state = {"step": -1}

    def on_state(sample: Any) -> None:
        m = decode(sample.payload.to_bytes())
        if isinstance(m, WorldState):
            state["step"] = max(state["step"], m.step)

    try:
        xvfb = subprocess.Popen(xvfb_argv(w, h), stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL, start_new_session=True)
        err = open(work / "up.err", "w+b")  # noqa: SIM115 (read while it runs)
        argv = [sys.executable, "-m", "swarm.cli", "up", "--robots", str(args.robots),
                "--steps", str(args.steps), "--clock", args.clock, "--viewer", "web",
                "--web-port", str(args.web_port), "--port", str(args.port),
                "--run", RUN, "--run-dir", str(work / "run")]
        up = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=err,
                              start_new_session=True)
        url, t0, shot = None, None, work / "shot.png"
        while up.poll() is None:
            time.sleep(0.5 if t0 is None else args.every)
            text = (work / "up.err").read_text(errors="replace")
            if url is None and (opened := open_browser(text, w, h, work)) is not None:
                url, browser = opened
            if browser is None:
                continue
            if session is None:
                session = _until(lambda: client_session(f"tcp/127.0.0.1:{args.port}"))
                session.declare_subscriber(keys.world_state(RUN), on_state)
            step = state["step"]
            if step < 0:
                continue
            t0 = time.monotonic() if t0 is None else t0
            subprocess.run(["import", "-display", DISPLAY, "-window", "root", str(shot)],
                           check=True)
            shown, box, note = _read(shot, w, h)
            samples.append({"s": round(time.monotonic() - t0, 1), "run_step": step,
                            "shown": shown, "box_text": box, "latency_text": note})
            print(samples[-1], flush=True)
            shutil.copyfile(shot, out.with_suffix(".png"))  # (work may be another disk)
        if url is None:
            print((work / "up.err").read_text(errors="replace"), file=sys.stderr)
            sys.exit("viewer_lag_browser: the run ended before the viewer opened")
    finally:
        if session is not None:
            session.close()
        for proc in (browser, up, xvfb):
            _stop(proc)
        shutil.rmtree(work, ignore_errors=True)
    read = [s for s in samples if s["shown"] is not None]
    record = {"machine": _machine(),
              "command": "python benchmarks/viewer_lag_browser.py " + " ".join(sys.argv[1:]),
              "robots": args.robots, "steps": args.steps, "clock": args.clock,
              "samples": samples, "grabs": len(samples), "read": len(read),
              # the viewer follows the latest step: the run's step at the grab less the shown
              "behind_max": max((s["run_step"] - s["shown"] for s in read), default=None),
              "behind_mean": (sum(s["run_step"] - s["shown"] for s in read) / len(read)
                              if read else None),
              "notes": "s: seconds since the first grab; run_step: the step of the run's "
                       "last world state before the grab; shown: the step in the viewer's time "
                       "box (Tesseract); latency_text: the viewer's own latency note, top left, "
                       "as read. Chromium with SwiftShader (software GL) under Xvfb."}
    out.write_text(json.dumps(record, indent=1) + "\n")
    print(f"wrote {out} ({len(read)} of {len(samples)} grabs read, behind at most "
          f"{record['behind_max']} steps) and {out.with_suffix('.png')}")
    return 0


def _machine() -> dict[str, Any]:
    from swarm.bench.harness import machine

    return machine()


if __name__ == "__main__":
    sys.exit(main())
