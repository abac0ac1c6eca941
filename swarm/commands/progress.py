"""`swarm up`'s progress on the terminal: agents coming up, then a live bar."""
from __future__ import annotations

import subprocess
import sys
import time
from typing import Any


def follow(router: Any, run: str, teams: dict[str, int], steps: int,
            world: subprocess.Popen[bytes], t0: float) -> None:
    """Show progress until the world server exits: agents coming up, then the live bar
    (`progress_line`): on a terminal one line rewritten in place, else a line every 10%."""
    from swarm.protocol import keys
    from swarm.protocol.codec import decode
    from swarm.protocol.messages import WorldState
    from swarm.transport.zenoh import watch_liveliness

    live: dict[str, set[int]] = {team: set() for team in teams}
    state: dict[str, Any] = {"msg": None}
    rate = _Rate()
    agents = sum(teams.values())

    def alive(key: str, up: bool) -> None:
        who = keys.alive_robot(key)
        if who is not None and who[0] in live:  # agents only, not the bridge
            (live[who[0]].add if up else live[who[0]].discard)(who[1])

    def on_state(sample: Any) -> None:
        msg = decode(sample.payload.to_bytes())
        if isinstance(msg, WorldState) and (state["msg"] is None
                                            or msg.step > state["msg"].step):
            state["msg"] = msg
            rate.mark(msg.step, time.monotonic())
            if msg.step + 2 >= steps and state.get("final") is None:
                # who is live as the last step begins: the robots leave as soon as they
                # have acted on it (finished, not lost), before its state comes out
                state["final"] = {team: len(ids) for team, ids in live.items()}

    session = router.session
    watch = watch_liveliness(session, keys.alive_all(run), alive)
    sub = session.declare_subscriber(keys.world_state(run), on_state)
    bar = _Progress()
    try:
        announced = False
        reported = 0
        while world.poll() is None:
            time.sleep(0.2)
            msg = state["msg"]
            up = state.get("final") or {team: len(ids) for team, ids in live.items()}
            if not announced:
                bar.show(f"agents live {sum(up.values())}/{agents}")
                if sum(up.values()) >= agents or msg is not None:
                    announced = True
                    bar.done(f"swarm up: {sum(up.values())}/{agents} agents live after "
                             f"{time.monotonic() - t0:.1f} s")
                continue
            if msg is None:
                continue
            text = progress_line(msg.step + 1, steps, rate.per_s(), up, teams, msg.score,
                                 msg.captures, msg.taken)
            bar.show(text)
            tenth = (msg.step + 1) * 10 // max(steps, 1)
            if not bar.tty and tenth > reported:  # a log line every 10% off a terminal
                reported = tenth
                print(f"swarm up: {text}, {time.monotonic() - t0:.0f} s", file=sys.stderr)
        bar.done(None)
    finally:
        sub.undeclare()
        watch.undeclare()


def progress_line(step: int, steps: int, per_s: float | None, up: dict[str, int],
                  teams: dict[str, int], score: int, captures: int, taken: int,
                  width: int = 20) -> str:
    """`[#####---------------] step 50/200  0.42 steps/s  ETA 6m  live swat 100/100
    scout 20/20  score 48 (captures 48, taken 0)`."""
    done = min(max(step, 0), steps)
    filled = done * width // max(steps, 1)
    bar = "#" * filled + "-" * (width - filled)
    speed = "-- steps/s" if not per_s else f"{per_s:.2f} steps/s"
    eta = "" if not per_s else f"  ETA {_duration((steps - done) / per_s)}"
    alive = " ".join(f"{team} {up.get(team, 0)}/{n}" for team, n in teams.items())
    return (f"[{bar}] step {done}/{steps}  {speed}{eta}  live {alive}  "
            f"score {score} (captures {captures}, taken {taken})")


def _duration(seconds: float) -> str:
    s = round(seconds)
    return f"{s // 60}m{s % 60:02d}s" if s >= 60 else f"{s}s"


class _Rate:
    """Steps per wall second over the last `window` steps."""

    def __init__(self, window: int = 10) -> None:
        self.marks: list[tuple[int, float]] = []
        self.window = window

    def mark(self, step: int, now: float) -> None:
        self.marks = [*self.marks[-self.window:], (step, now)]

    def per_s(self) -> float | None:
        if len(self.marks) < 2:
            return None
        (s0, t0), (s1, t1) = self.marks[0], self.marks[-1]
        return (s1 - s0) / (t1 - t0) if t1 > t0 else None


class _Progress:
    """One status line on a terminal (rewritten in place); plain lines otherwise."""

    def __init__(self) -> None:
        self.tty = sys.stderr.isatty()

    def show(self, text: str) -> None:
        if self.tty:
            sys.stderr.write("\r\033[K" + text)
            sys.stderr.flush()

    def done(self, text: str | None) -> None:
        if self.tty:
            sys.stderr.write("\r\033[K")
        if text:
            print(text, file=sys.stderr)
