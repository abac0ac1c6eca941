"""Measured figures in the docs, each tied to the results file it comes from.

A figure in README.md or docs/*.md that a run measured is written as a markdown link to its
results file, the link's title naming where in that JSON the number is::

    Init top-1 is [0.665](results/nac.json "metrics/validation/init_top1") on validation.

A reader follows the link to the data; `swarm bench figures` (and the test suite) reads every
such link, looks the value up and checks that the text is that value as the text writes it:

- the path's segments are separated by ``/``: a key of an object, an index of a list, or
  ``field=value``, the first object of a list whose ``field`` is ``value`` (as text); a
  path may end with `` *N``, a factor the value is multiplied by (``median_s *1000``: the
  JSON holds seconds, the text milliseconds);
- the text's own form says how the value is written: its decimals, a leading ``+`` (a
  signed figure), thousands separators, and a trailing ``%`` (the JSON holds a fraction,
  written as a percentage). A minus may be ``-`` or ``−``.

`swarm bench figures --fix` writes each figure again from its JSON, in the form it has, after
a rerun. A figure the docs cannot tie to a results file does not belong in them.
"""
from __future__ import annotations

import json
import math
import re
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from swarm.errors import SwarmError

LINK = re.compile(r"\[(?P<text>[^\[\]]+)\]\((?P<file>(?:docs/)?results/[\w./-]+\.json) "
                  r"\"(?P<path>[^\"]+)\"\)")
NUMBER = re.compile(r"(?P<sign>[+\-\u2212]?)(?P<int>\d{1,3}(?:,\d{3})+|\d+)"
                    r"(?:\.(?P<dec>\d+))?(?P<pct>%?)")


@dataclass(frozen=True)
class Figure:
    """One linked figure: where it is, what it says and where its value lives."""

    doc: Path
    line: int
    text: str
    file: Path  # the results file, resolved against the doc's folder
    path: str
    span: tuple[int, int]  # the text's offsets in the doc

    def where(self) -> str:
        return f"{self.doc}:{self.line}"


def find(doc: Path) -> list[Figure]:
    """Every linked figure of one markdown file."""
    text = doc.read_text()
    out = []
    for m in LINK.finditer(text):
        out.append(Figure(doc, text.count("\n", 0, m.start()) + 1, m["text"],
                          (doc.parent / m["file"]).resolve(), m["path"], m.span("text")))
    return out


def lookup(data: Any, path: str) -> Any:
    """The value at `path` (module docstring) in parsed JSON; SwarmError if there is none."""
    node = data
    for seg in path.split("/"):
        if isinstance(node, dict):
            if seg not in node:
                raise SwarmError(f"no key {seg!r} (of {', '.join(map(str, list(node)[:8]))})")
            node = node[seg]
        elif isinstance(node, list):
            if "=" in seg:
                field, want = seg.split("=", 1)
                hits = [x for x in node if isinstance(x, dict) and str(x.get(field)) == want]
                if not hits:
                    raise SwarmError(f"no element with {field} = {want!r}")
                node = hits[0]
            elif seg.lstrip("-").isdigit() and -len(node) <= int(seg) < len(node):
                node = node[int(seg)]
            else:
                raise SwarmError(f"{seg!r} is not an index of a list of {len(node)}")
        else:
            raise SwarmError(f"{seg!r}: the path goes past a value ({node!r})")
    return node


def value_of(data: Any, spec: str) -> Any:
    """`lookup` of a figure's path, times its factor if it names one (`` *N``)."""
    path, star, factor = spec.partition(" *")
    value = lookup(data, path.strip())
    if not star:
        return value
    try:
        scale = float(factor)
    except ValueError:
        raise SwarmError(f"{factor!r} is not a factor") from None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SwarmError(f"the JSON holds {value!r}, not a number to scale")
    return value * scale


def render(value: Any, like: str) -> str:
    """`value` written in the form of `like` (module docstring)."""
    m = NUMBER.fullmatch(like.strip())
    if m is None:
        raise SwarmError(f"{like!r} is not a number the figures check can read")
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise SwarmError(f"the JSON holds {value!r}, not a finite number")
    dec = len(m["dec"] or "")
    v = float(value) * (100.0 if m["pct"] else 1.0)
    if round(v, dec) == 0:
        v = 0.0  # no "-0.0"
    spec = ("+" if m["sign"] == "+" else "") + ("," if "," in m["int"] else "") + f".{dec}f"
    out = format(v, spec) + m["pct"]
    return out.replace("-", "\u2212") if "\u2212" in like else out


@dataclass(frozen=True)
class Mismatch:
    figure: Figure
    reason: str

    def __str__(self) -> str:
        f = self.figure
        return f"{f.where()}: {f.text!r} ({f.file.name} {f.path}): {self.reason}"


def check(docs: Iterable[Path]) -> tuple[list[Figure], list[Mismatch]]:
    """(every linked figure, those whose text is not their JSON's value)."""
    figures = [f for doc in docs for f in find(doc)]
    cache: dict[Path, Any] = {}
    bad = []
    for f in figures:
        try:
            if f.file not in cache:
                if not f.file.is_file():
                    raise SwarmError(f"no results file {f.file}")
                cache[f.file] = json.loads(f.file.read_text())
            want = render(value_of(cache[f.file], f.path), f.text)
        except (SwarmError, ValueError) as e:
            bad.append(Mismatch(f, str(e)))
            continue
        if want != f.text.strip():
            bad.append(Mismatch(f, f"the JSON says {want}"))
    return figures, bad


def fix(docs: Iterable[Path]) -> int:
    """Write every linked figure again from its JSON; the number of figures changed. A
    figure whose path does not resolve is left as it is (`check` names it)."""
    changed = 0
    cache: dict[Path, Any] = {}
    for doc in docs:
        text = doc.read_text()
        parts, last = [], 0
        for f in find(doc):
            try:
                if f.file not in cache:
                    cache[f.file] = json.loads(f.file.read_text())
                new = render(value_of(cache[f.file], f.path), f.text)
            except (OSError, SwarmError, ValueError):
                continue
            if new != f.text:
                parts += [text[last:f.span[0]], new]
                last = f.span[1]
                changed += 1
        if last:
            doc.write_text("".join(parts) + text[last:])
    return changed


def docs(root: Path) -> list[Path]:
    """README.md and docs/*.md of a checkout (results.md included: its figures are rendered)."""
    return [p for p in [root / "README.md", *sorted((root / "docs").glob("*.md"))] if p.is_file()]


__all__ = ["Figure", "Mismatch", "check", "docs", "find", "fix", "lookup", "render", "value_of"]
