"""What a shipped learned model was trained against: a digest of the source files that give
its inputs their meaning (the NAC features, the RL observations). A test compares the
digest a model carries with the code's, so a change to those files fails until the model
is trained again."""
from __future__ import annotations

import hashlib
from collections.abc import Iterable
from pathlib import Path

ROOT = Path(__file__).resolve().parent  # the swarm package


def source_fingerprint(patterns: Iterable[str]) -> str:
    """12 hex digits over the package files matching `patterns` (globs relative to the
    package), in pattern order, each file sorted by path and hashed with its path."""
    h = hashlib.sha256()
    for pattern in patterns:
        for p in sorted(ROOT.glob(pattern)):
            h.update(p.relative_to(ROOT).as_posix().encode() + b"\0" + p.read_bytes())
    return h.hexdigest()[:12]
