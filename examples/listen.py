"""Listen to a running swarm from a foreign Zenoh client and print the score each step.

Shows: a client session of the swarm's router (`swarm.transport.zenoh.client_session`),
the run's key expressions (`swarm.protocol.keys`: `world_state(run)` each step,
`episode_end(run)` once), and the one codec of the wire messages
(`swarm.protocol.codec.decode`: bytes -> a message dataclass, or None for bytes it
refuses). Anything that speaks Zenoh and msgpack can listen the same way (docs/protocol.md).

Start a swarm, then listen beside it (same router, same run id):

    .venv/bin/python examples/by_hand.py -p 7447 -r demo -n 12 -t 60 --viewers 1 &
    .venv/bin/python examples/listen.py -c tcp/127.0.0.1:7447 -r demo --viewer

    .venv/bin/swarm up --robots 20 --steps 100 --viewer none --run demo &
    .venv/bin/python examples/listen.py -r demo -m 10   # the first 10 steps it hears

With `--viewer` the listener holds a viewer liveliness token, so that a world server
started with `--viewers 1` waits for it before its first step: then no step is missed.
Exits 0 at the episode's end (or after `--max-steps` states), 1 if the router cannot be
reached or nothing arrives for `--timeout` seconds.
"""
from __future__ import annotations

import argparse
import os
import queue
import time
from typing import Any

import swarm
from swarm.protocol import keys
from swarm.protocol.codec import decode
from swarm.protocol.messages import EpisodeEnd, WorldState
from swarm.transport.zenoh import client_session, declare_token

END_GRACE_S = 1.0  # after the episode's end, how long to wait for states still on the way


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description="print a running swarm's score each step")
    p.add_argument("-c", "--connect", default="tcp/127.0.0.1:7447",
                   help="the swarm's Zenoh router (default: %(default)s)")
    p.add_argument("-r", "--run", default="swarm",
                   help="the run id: keys swarm/<run>/... (default: %(default)s)")
    p.add_argument("-m", "--max-steps", type=int, default=0,
                   help="stop after this many world states (default 0: at the episode's end)")
    p.add_argument("-t", "--timeout", type=float, default=30.0,
                   help="give up after this many seconds without a message, or without "
                        "reaching the router (default: %(default)s)")
    p.add_argument("--viewer", action="store_true",
                   help="hold a viewer token: a world server with --viewers 1 waits for it")
    return p.parse_args(argv)


def connect(endpoint: str, timeout: float) -> Any:
    """A client session of the router at `endpoint`, retried until `timeout` seconds have
    passed (the router may still be starting); SwarmError (one line) if it never answers."""
    end = time.monotonic() + timeout
    while True:
        try:
            return client_session(endpoint)
        except swarm.SwarmError:
            if time.monotonic() >= end:
                raise
            time.sleep(0.25)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        keys.check_name(args.run, "run id")
        session = connect(args.connect, args.timeout)
    except (ValueError, swarm.SwarmError) as e:
        print(f"error: {e}", flush=True)
        return 1
    # Always close a Zenoh session (here: leaving the `with`), also on errors: a process
    # that leaves one open can hang when the interpreter exits.
    with session:
        try:
            return listen(session, args)
        except KeyboardInterrupt:
            return 130


def listen(session: Any, args: argparse.Namespace) -> int:
    """Print each WorldState of the run until its EpisodeEnd; the exit code."""
    # Zenoh calls these on its own threads: hand the bytes over, decode here. Keep the
    # handles: a liveliness token is undeclared as soon as its handle is garbage-collected.
    inbox: queue.Queue[bytes] = queue.Queue()
    handles = [session.declare_subscriber(key, lambda s: inbox.put(s.payload.to_bytes()))
               for key in (keys.world_state(args.run), keys.episode_end(args.run))]
    if args.viewer:  # declared after the subscribers: once it is seen, they are in place
        handles.append(declare_token(session, keys.alive(args.run, keys.VIEWER, os.getpid())))
    print(f"listening on {keys.run_all(args.run)} via {args.connect}", flush=True)
    states, last_step = 0, -1
    ended: EpisodeEnd | None = None
    end_by = 0.0
    while ended is None or last_step < ended.step - 1:
        wait = args.timeout if ended is None else end_by - time.monotonic()
        try:
            data = inbox.get(timeout=max(wait, 0.0))
        except queue.Empty:
            if ended is not None:
                break  # the last states are not coming
            what = "nothing" if states == 0 else f"nothing more after {states} states"
            print(f"error: {what} from run {args.run!r} on {args.connect} within "
                  f"{args.timeout:g} s (is a swarm running with that run id?)", flush=True)
            return 1
        msg = decode(data)  # None: bytes that are not a valid message (dropped)
        if isinstance(msg, WorldState):
            if states == 0:
                print(f"{'step':>5}{'time s':>8}{'captures':>10}{'taken':>7}{'score':>7}"
                      f"{'utility':>10}", flush=True)
            states, last_step = states + 1, max(last_step, msg.step)
            print(f"{msg.step:>5}{msg.time:>8.1f}{msg.captures:>10}{msg.taken:>7}"
                  f"{msg.score:>7}{msg.utility:>10.3f}", flush=True)
            if args.max_steps and states >= args.max_steps:
                print(f"stopped after {states} states", flush=True)
                return 0
        elif isinstance(msg, EpisodeEnd) and ended is None:
            # The end comes on another subscription, whose callback Zenoh may run on
            # another thread: it can overtake the last states, so give them a moment.
            ended, end_by = msg, time.monotonic() + END_GRACE_S
    print(f"episode ended at step {ended.step} ({ended.reason}); {states} states heard",
          flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
