"""The Rerun bridge: one process subscribes to a run and logs it to one recording.

One process owns the logging (docs/runtime.md, "The live viewer"): it
listens to `world/state` (true state, for the operator only) and `view/swat` (the team's
estimate) and logs, on the timeline "step", one entity per team (batched: the viewer slows
with hundreds of entities) coloured by team, headings, sensing ranges as thin outlines,
the robot-task links coloured by task, targets, resources, the GMM estimate and the score;
the territory's bounds and regions once, as static data. A blueprint lays it out: one
large map, north up, beside a time series of captures, taken, score and utility. Sinks: a
native viewer (`spawn`), the web viewer served from the wheel on localhost (`web`; its
address is `web_url`), and/or an .rrd file (`rerun FILE` replays it). It exits when the
world server ends the episode.
"""
from __future__ import annotations

import logging
import os
import queue
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from swarm.config import scenario_from_json
from swarm.errors import SwarmError
from swarm.protocol import keys
from swarm.protocol.codec import DropCounter, decode
from swarm.protocol.messages import EpisodeEnd, TeamView, WorldInfo, WorldState
from swarm.transport.zenoh import client_session, declare_token, fetch, sync
from swarm.viz.address import GRPC_PORT, GRPC_URL, web_url
from swarm.viz.scene import Scene, headings, outlines, region_lines, scene, task_colour

log = logging.getLogger("viz")
TEAM_COLOURS = {"swat": (40, 110, 240), "scout": (40, 200, 120), "target": (230, 50, 50)}
RESOURCE_COLOUR, GMM_COLOUR = (250, 200, 40), (250, 160, 0)
# the legend: a column this far right of the territory, this wide, a row every LEGEND_ROW
LEGEND_GAP, LEGEND_WIDTH, LEGEND_ROW = 4.0, 30.0, 9.0


SERVER_MEMORY = "512MB"  # the web server's buffer for late viewers (oldest dropped first)
SCALARS = ("captures", "taken", "score", "utility")
REPORT_EVERY = 10  # steps between the bridge's log lines on how it keeps up  # the time-series panel, in this order


def blueprint(size: float) -> rrb.Blueprint:
    """One large map of the territory (everything under `world/`, north up, fitted to the
    workspace) beside a time series of the score's counters and the team utility; the side
    panels start collapsed."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial2DView(origin="world", name="territory",
                              visual_bounds=rrb.VisualBounds2D(
                                  x_range=[-2.0, size + LEGEND_GAP + LEGEND_WIDTH],
                                  y_range=[-2.0, size + 2.0])),
            rrb.TimeSeriesView(origin="score", name="captures, taken, score, utility"),
            column_shares=[3, 1]),
        rrb.BlueprintPanel(state="collapsed"), rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed"))


def open_sinks(viewer: str, rrd: str | None, web_port: int,
               size: float = 100.0) -> subprocess.Popen[bytes] | None:
    """Point the recording at its sinks and send the blueprint; the web viewer's server
    process, if one started.

    `web` starts `rerun --serve-web --bind 127.0.0.1` (loopback only) as a process of its
    own (`DIE_WITH_PARENT` ends it with the bridge) with a bounded buffer (`SERVER_MEMORY`),
    and streams to its Rerun Relay over gRPC (`GRPC_URL`)."""
    rr.init("swarm", spawn=False)
    sinks: list[Any] = []
    server = None
    if viewer == "spawn":
        rr.spawn(connect=False, port=GRPC_PORT)
        sinks.append(rr.GrpcSink(GRPC_URL))
    elif viewer == "web":
        server = subprocess.Popen([sys.executable, "-c", DIE_WITH_PARENT, rerun_binary(),
                                   "--serve-web", "--bind", "127.0.0.1", "--port",
                                   str(GRPC_PORT), "--web-viewer-port", str(web_port),
                                   "--server-memory-limit", SERVER_MEMORY],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                  start_new_session=True)
        sinks.append(rr.GrpcSink(GRPC_URL))
        print(f"web viewer: {web_url(web_port)}", file=sys.stderr)
    if rrd:
        sinks.append(rr.FileSink(rrd))
    if sinks:
        rr.set_sinks(*sinks)
    rr.send_blueprint(blueprint(size))
    return server


def rerun_binary() -> str:
    """The rerun viewer's own executable (the wheel's `rerun_cli/rerun`), so that the
    server is one process that `DIE_WITH_PARENT` reaches; else the `rerun` script."""
    try:
        import rerun_cli

        exe = Path(rerun_cli.__file__).resolve().parent / "rerun"
        if exe.is_file() and os.access(exe, os.X_OK):
            return str(exe)
    except ImportError:
        pass
    script = Path(sys.executable).parent / "rerun"
    return str(script if script.exists() else "rerun")


# Run a program (argv[1:]) that the kernel sends SIGTERM when the process that started it
# ends, however it ends (a SIGKILLed bridge runs no `finally` to stop its web server): the
# parent-death signal is set in the new process, then survives its exec. Linux only;
# elsewhere the program just runs. (A `preexec_fn` would do it in the forked child of a
# process with threads, which is unsafe.)
DIE_WITH_PARENT = (
    "import ctypes, os, signal, sys\n"
    "try:\n"
    "    ctypes.CDLL(None).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG\n"
    "except (OSError, AttributeError):\n"
    "    pass\n"
    "os.execvp(sys.argv[1], sys.argv[1:])\n")


def north_up(xy: np.ndarray, size: float) -> np.ndarray:
    """World metres (y north) to the 2D view's coordinates (y down)."""
    out = np.array(xy, dtype=float).reshape(-1, 2)
    out[:, 1] = size - out[:, 1]
    return out


def log_static(size: float, regions: int) -> None:
    """What does not move: the territory's bounds, its regions and the series' styles."""
    rr.log("world/bounds", rr.Boxes2D(centers=[(size / 2, size / 2)],
                                      half_sizes=[(size / 2, size / 2)], colors=(90, 90, 90)),
           static=True)
    rr.log("world/regions", rr.LineStrips2D([north_up(s, size) for s in region_lines(size,
                                                                                    regions)],
                                            colors=(70, 70, 70), radii=0.08), static=True)
    for name in SCALARS:
        rr.log(f"score/{name}", rr.SeriesLines(names=name, widths=2.0), static=True)
    log_legend(size)


def legend() -> list[tuple[str, tuple[int, ...], str]]:
    """What the map's colours mean: (label, colour, "point" | "line"), top to bottom."""
    return [("SWAT (UGV)", TEAM_COLOURS["swat"], "point"),
            ("SCOUT (UAV)", TEAM_COLOURS["scout"], "point"),
            ("TARGET (intruder)", TEAM_COLOURS["target"], "point"),
            ("resource", RESOURCE_COLOUR, "point"),
            ("cluster estimate", GMM_COLOUR, "line"),
            ("task link (a colour a task)", task_colour(3), "line"),
            ("idle", task_colour(-1), "line")]


def log_legend(size: float) -> None:
    """The legend, as a column of labelled marks right of the territory (static)."""
    entries = legend()
    x = size + LEGEND_GAP + LEGEND_WIDTH / 2
    rows = [(label, c, kind, LEGEND_ROW * (k + 1)) for k, (label, c, kind) in enumerate(entries)]
    points = [r for r in rows if r[2] == "point"]
    lines = [r for r in rows if r[2] == "line"]
    rr.log("world/legend/marks", rr.Points2D([(x, y) for *_, y in points], radii=1.2,
                                             colors=[c for _, c, _, _ in points],
                                             labels=[lab for lab, *_ in points],
                                             show_labels=True), static=True)
    rr.log("world/legend/lines", rr.LineStrips2D([[(x - 2.5, y), (x + 2.5, y)]
                                                  for *_, y in lines], radii=0.35,
                                                 colors=[c for _, c, _, _ in lines],
                                                 labels=[lab for lab, *_ in lines],
                                                 show_labels=True), static=True)


def log_scene(sc: Scene, sensing: dict[str, float], size: float) -> None:
    rr.set_time("step", sequence=sc.step)
    for name, (xy, th, ids) in sc.teams.items():
        screen = north_up(xy, size)
        colour = TEAM_COLOURS[name]
        rr.log(f"world/{name}/robots", rr.Points2D(screen, radii=0.8, colors=colour,
                                                   labels=[str(i) for i in ids.tolist()],
                                                   show_labels=False))
        rr.log(f"world/{name}/heading", rr.LineStrips2D(
            [north_up(h, size) for h in headings(xy, th)], colors=colour, radii=0.15))
        r = sensing.get(name, 0.0)
        rr.log(f"world/{name}/sensing", rr.LineStrips2D(
            [north_up(c, size) for c in outlines(xy, r)], colors=(*colour, 90), radii=0.06))
    rr.log("world/coalitions", rr.LineStrips2D(
        [north_up(link, size) for link in sc.links],
        colors=[task_colour(t) for t in sc.link_tasks], radii=0.12))
    rr.log("world/resources", rr.Points2D(north_up(sc.resources, size), radii=0.5,
                                          colors=RESOURCE_COLOUR))
    rr.log("world/gmm", rr.LineStrips2D([north_up(ring, size) for ring in sc.rings],
                                        colors=GMM_COLOUR, radii=0.12))
    for name, value in sc.scalars.items():
        rr.log(f"score/{name}" if name in SCALARS else f"counts/{name}", rr.Scalars(value))


def run_bridge(connect: str, run: str, viewer: str, rrd: str | None, web_port: int = 9090,
               idle_timeout: float = 120.0) -> int:
    logging.basicConfig(level=logging.INFO, format="viz: %(message)s")
    try:
        session = client_session(connect)
    except SwarmError as e:
        log.error("%s", e)
        return 2
    q: queue.Queue[bytes] = queue.Queue()
    subs = [session.declare_subscriber(k, lambda s: q.put(s.payload.to_bytes()))
            for k in (keys.world_state(run), keys.team_view(run, "swat"), keys.episode_end(run))]
    sync(session)
    token = declare_token(session, keys.alive(run, keys.VIEWER, os.getpid()))
    drops = DropCounter()
    info = _info(session, run, drops)
    sensing = {"swat": 0.0, "scout": 0.0, "target": 0.0}
    size, regions = 100.0, 3
    if info is not None:
        cfg = scenario_from_json(info.config)
        sensing = {"swat": cfg.swat.sensing, "scout": cfg.scout.sensing,
                   "target": cfg.target.sensing}
        size, regions = cfg.world.size, cfg.world.regions
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))  # stop cleanly: flush the .rrd
    server = open_sinks(viewer, rrd, web_port, size)
    log_static(size, regions)
    view: TeamView | None = None
    logged, spent = 0, 0.0
    try:
        while True:
            try:
                msg = decode(q.get(timeout=idle_timeout), drops)
            except queue.Empty:
                log.warning("nothing from run %r for %.0f s; stopping", run, idle_timeout)
                break
            if isinstance(msg, TeamView):
                view = msg
            elif isinstance(msg, WorldState):
                t0 = time.perf_counter()
                log_scene(scene(msg, view), sensing, size)
                logged += 1
                spent += time.perf_counter() - t0
                if logged % REPORT_EVERY == 0:  # is the bridge keeping up? (docs/runtime.md)
                    log.info("logged step %d: %.1f ms a step, %d messages waiting",
                             msg.step, 1e3 * spent / logged, q.qsize())
            elif isinstance(msg, EpisodeEnd):
                break
    except KeyboardInterrupt:
        pass
    finally:
        rr.disconnect()  # flushes and closes the sinks (the .rrd is complete), first: with
        # the router gone (its supervisor killed) closing the session can take seconds
        token.undeclare()
        for s in subs:
            s.undeclare()
        session.close()
        if server is not None:
            _stop_group(server)
    log.info("logged %d steps%s", logged, f" to {rrd}" if rrd else "")
    return 0


def _stop_group(proc: subprocess.Popen[bytes]) -> None:
    """Stop a process and whatever it forked (its own session): TERM, then KILL."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(timeout=5)
            return
        except subprocess.TimeoutExpired:
            continue


def _info(session: Any, run: str, drops: DropCounter, timeout: float = 30.0) -> WorldInfo | None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        data = fetch(session, keys.world_info(run), timeout=1.0)
        msg = None if data is None else decode(data, drops)
        if isinstance(msg, WorldInfo):
            return msg
        time.sleep(0.2)
    log.warning("no world info for run %r; drawing without sensing ranges", run)
    return None
