"""Live lag at the viewer's gRPC server, without a browser.

The step a run is at (its world state over Zenoh) against the steps a headless gRPC client
(`rerun URL --save FILE`) has received, every 5 s. It prints (seconds, run step, steps
received) and, at the end, the list as JSON. The client's `/score/score` rows are one
static row plus one a step.

    swarm up --robots 170 --steps 40 --viewer web --run lag --port 7622 &
    python benchmarks/viewer_lag.py lag 7622 140 [OUT.json]

With OUT.json it also writes the samples there, with the most steps the client was behind
the run (`behind_max`), the rerun-sdk version and the machine (with the commit).

(docs/runtime.md, "The live viewer").
"""
from __future__ import annotations

import json
import re
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from swarm.protocol import keys
from swarm.protocol.codec import decode
from swarm.protocol.messages import WorldState
from swarm.transport.zenoh import client_session
from swarm.viz.address import GRPC_PORT, GRPC_URL

RERUN = str(Path(sys.executable).parent / "rerun")
GRPC = ("127.0.0.1", GRPC_PORT)  # the bridge's Rerun Relay (swarm.viz.address)


def _until(test: Any) -> Any:
    while True:
        try:
            return test()
        except Exception:  # noqa: BLE001 - not up yet
            time.sleep(0.5)


def main() -> int:
    run, port, duration = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
    output = sys.argv[4] if len(sys.argv) > 4 else None
    state = {"step": -1}

    def on_state(sample: Any) -> None:
        m = decode(sample.payload.to_bytes())
        if isinstance(m, WorldState):
            state["step"] = max(state["step"], m.step)

    session = _until(lambda: client_session(f"tcp/127.0.0.1:{port}"))
    tmp = Path(tempfile.mkdtemp(prefix="viewer-lag-"))
    live, copy = tmp / "live.rrd", tmp / "copy.rrd"
    client = None
    out: list[tuple[float, int, int]] = []
    try:
        sub = session.declare_subscriber(keys.world_state(run), on_state)
        _until(lambda: socket.create_connection(GRPC, timeout=1).close())
        client = subprocess.Popen([RERUN, GRPC_URL, "--port",
                                   "9899", "--save", str(live)],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        t0 = time.monotonic()
        while time.monotonic() - t0 < duration:
            time.sleep(5)
            if not live.exists():
                continue
            shutil.copy(live, copy)
            step = state["step"]
            p = subprocess.run([RERUN, "rrd", "print", str(copy)], capture_output=True,
                               text=True, check=False)
            rows = sum(int(m.group(1)) for m in
                       re.finditer(r"with (\d+) rows .* - /score/score ", p.stdout))
            out.append((round(time.monotonic() - t0, 1), step, max(rows - 1, 0)))
            print(out[-1], flush=True)
        sub.undeclare()
    finally:
        if client is not None:
            client.terminate()
            client.wait(timeout=10)
        session.close()
        shutil.rmtree(tmp, ignore_errors=True)
    print(json.dumps(out))
    if output is not None:
        Path(output).write_text(json.dumps(_record(out, run, port, duration), indent=1) + "\n")
    return 0


def _record(out: list[tuple[float, int, int]], run: str, port: int,
            duration: float) -> dict[str, Any]:
    """The samples as a results file: (seconds, run step, steps received) each."""
    from importlib.metadata import version

    from swarm.bench.harness import machine

    return {"machine": machine(),
            "command": f"python benchmarks/viewer_lag.py {run} {port} {duration:g}",
            "rerun_sdk": version("rerun-sdk"),
            "samples": [list(x) for x in out],
            # the run's step s has s + 1 score rows (steps 0..s) once the client holds them
            "behind_max": max((step + 1 - got for _, step, got in out if step >= 0), default=0),
            "notes": "seconds since the client connected, the step the run's world state "
                     "was at, the steps of /score/score the headless client had received"}


if __name__ == "__main__":
    sys.exit(main())
