"""Files other processes read while they are written."""
from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any


def write_json_atomic(path: str | Path, data: Any) -> None:
    """`data` as JSON at `path`, atomically: a reader sees the old file or the whole new one,
    never half of one (a supervisor polls the summaries and stats its children write)."""
    tmp = f"{path}.tmp"
    with open(tmp, "w") as f:
        json.dump(data, f)
    os.replace(tmp, path)


__all__ = ["write_json_atomic"]
