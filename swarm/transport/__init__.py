"""The transports the coalition algorithms speak (docs/architecture.md, "Transport").

- `base`: `Radio`, the one interface (one robot's end of the medium), its `Counters` and
  `Envelope`.
- `memory`: `MemoryNetwork`, the in-memory medium, and its per-robot `MemoryRadio`.
- `packets`: the wire half of a radio over bytes (header stamping, the receive filter).
- `zenoh`: `ZenohRadio`, `Router`, `zenoh_config` -- the only module importing zenoh.

Nothing is imported here, so importing the package never loads zenoh (or scipy).
"""
