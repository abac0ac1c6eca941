"""What one agent counts over its run, and the JSON file it leaves (`--stats-dir`)."""
from __future__ import annotations

import math
import os
import sys
from dataclasses import dataclass, field

from swarm.files import write_json_atomic


@dataclass
class AgentStats:
    """What one agent counted over its run (written as JSON with `--stats-dir`)."""

    robot: int
    team: str = ""
    pid: int = 0
    steps: int = 0
    triggers: int = 0
    rounds: int = 0
    quiet_rounds: int = 0  # lockstep: rounds it stepped but did not answer (nothing to say)
    packets_sent: int = 0
    packets_heard: int = 0
    stale_packets: int = 0  # of a finished round or trigger: arrived too late to be read
    missing_packets: int = 0  # announced by the clock, not heard within PACKET_WAIT
    # realtime: views skipped because a newer one was already waiting; rounds started on
    # the wait's timeout rather than on every expected neighbour's packet
    views_overtaken: int = 0
    round_timeouts: int = 0
    echoes: int = 0  # its own packets, heard back on its own cell
    not_neighbour: int = 0  # heard from a robot the problem's radio graph does not link
    control_drops: int = 0  # control messages that failed to decode
    bad_messages: int = 0  # decoded but not actionable (inconsistent with the run)
    radio_drops: dict[str, int] = field(default_factory=dict)
    # the radio's coalition subscriptions: the most at once, and the mean over its moves
    subscriptions_max: int = 0
    subscriptions_mean: float = 0.0
    latency_s: list[float] = field(default_factory=list)
    step_wall_s: float = 0.0  # view to command, summed (waiting for neighbours included)
    cpu_s: float = 0.0  # process CPU time, user + system
    cpu_main_s: float = 0.0  # of which the main thread (the rest: zenoh's I/O threads)
    # main-thread CPU by phase: the view and the problem built from it, reading the radio
    # (decode and filter), the KS-COAL step, sending (encode and put)
    cpu_view_s: float = 0.0
    cpu_receive_s: float = 0.0
    cpu_coalition_s: float = 0.0
    cpu_send_s: float = 0.0
    # and the rest of it: start-up (session, run, declarations) until the first message,
    # decoding the world server's messages, starting a trigger (its problem's robot),
    # the motion command
    cpu_setup_s: float = 0.0
    cpu_decode_s: float = 0.0
    cpu_trigger_s: float = 0.0
    cpu_motion_s: float = 0.0
    # heavy libraries this process had imported at its end: an agent must not pay for
    # torch (NAC runs in numpy, swarm.nac.infer)
    heavy_modules: list[str] = field(default_factory=list)


HEAVY = ("torch", "torch_geometric", "rerun")


def write_stats(stats: AgentStats, stats_dir: str) -> None:
    stats.heavy_modules = [m for m in HEAVY if m in sys.modules]
    write_json_atomic(os.path.join(stats_dir, f"agent-{stats.robot}.json"),
                      {k: (v if not isinstance(v, float) or math.isfinite(v) else None)
                       for k, v in stats.__dict__.items()})
