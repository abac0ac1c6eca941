"""The one msgpack codec of the swarm: `encode(msg) -> bytes`, `decode(data) -> msg | None`.

A payload is the msgpack array `[SCHEMA, tag, [field, ...]]`, fields in the dataclass's
declaration order. `decode` never raises: bytes that are too large, not msgpack, of
another schema version, of an unknown tag, with the wrong number of fields or a field of
the wrong type return None and count one drop under a reason (`DropCounter`). msgpack
runs strict: str is str and bin is bin (raw=False), no extension types, no map keys other
than str, a size guard before unpacking. Floats must be finite (a NaN would poison every
comparison downstream). `encode` checks the same rules and raises ValueError on a message
that would not decode, so a sender's bug shows at the sender.

Schema policy (docs/protocol.md): SCHEMA changes whenever any message's fields change;
receivers drop every other version (reason "version"); there is no field-level evolution.
"""
from __future__ import annotations

import math
import types
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from typing import Annotated, Any, Union, get_args, get_origin, get_type_hints

import msgpack
import numpy as np

from swarm.protocol.messages import CONSUMER_CHECKED, MESSAGE_TYPES, Message, RadioHeader

SCHEMA = 2
MAX_SIZE = 1 << 20  # bytes; a coalition packet of 100 robots is a few kB

@dataclass
class DropCounter:
    """Refused payloads by reason: the codec's (`decode`) and a radio's
    (`swarm.transport.packets`), all listed in docs/protocol.md.

    Not locked: one counter per receiving thread (each radio has its own)."""

    counts: dict[str, int] = field(default_factory=dict)

    def add(self, reason: str, n: int = 1) -> None:
        self.counts[reason] = self.counts.get(reason, 0) + n

    def __getitem__(self, reason: str) -> int:
        return self.counts.get(reason, 0)

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def as_dict(self) -> dict[str, int]:
        return dict(self.counts)


DROPS = DropCounter()  # where decode counts when no counter is passed


class _Bad(Exception):
    """A field that does not match its declared type (internal to the codec)."""


Check = Callable[[Any], Any]


def _checker(tp: Any) -> Check:
    """A function that returns the value as type `tp` (tuples for arrays) or raises _Bad.

    Loops, not nested generator calls: decoding a coalition packet is a hot path of every
    agent (docs/runtime.md). Tuples of ints, and of int pairs (a chain's delta), have their
    own checkers."""
    origin, args = get_origin(tp), get_args(tp)
    if origin is Annotated:
        if CONSUMER_CHECKED in tp.__metadata__:
            return _check_tuple  # its reader checks the items (swarm.protocol.messages)
        return _checker(args[0])
    if tp is bool:
        return _check_bool
    if tp is int:
        return _check_int
    if tp is float:
        return _check_float
    if tp is str:
        return _check_str
    if origin in (Union, types.UnionType) and len(args) == 2 and type(None) in args:
        inner = _checker(next(a for a in args if a is not type(None)))
        return lambda v: None if v is None else inner(v)
    if origin is tuple and len(args) == 2 and args[1] is Ellipsis:
        if args[0] is int:
            return _check_ints
        if args[0] is float:
            return _float_rows(None)
        if args[0] is bool:
            return _check_bools
        row = get_args(args[0])
        if get_origin(args[0]) is tuple and row and all(a is float for a in row):
            return _float_rows(len(row))
        if get_origin(args[0]) is tuple and get_args(args[0]) == (int, int):
            return _check_int_pairs
        if get_origin(args[0]) in (Union, types.UnionType) \
                and set(get_args(args[0])) == {float, type(None)}:
            return _check_optional_floats
        item = _checker(args[0])
        return lambda v: tuple([item(x) for x in _seq(v)])
    if origin is tuple:
        items = tuple(_checker(a) for a in args)
        return lambda v: _fixed(v, items)
    raise TypeError(f"no wire type for {tp!r}")


def _check_bool(v: Any) -> bool:
    if v is True or v is False:
        return v
    raise _Bad


def _check_int(v: Any) -> int:
    if type(v) is int:
        return v
    raise _Bad


def _check_float(v: Any) -> float:
    if isinstance(v, float) or type(v) is int:
        f = float(v)
        if math.isfinite(f):
            return f
    raise _Bad


def _check_str(v: Any) -> str:
    if isinstance(v, str):
        return str(v)
    raise _Bad


def _seq(v: Any) -> tuple[Any, ...] | list[Any]:
    if isinstance(v, (tuple, list)):
        return v
    raise _Bad


def _check_tuple(v: Any) -> tuple[Any, ...]:
    if type(v) is tuple:
        return v
    raise _Bad


def _check_ints(v: Any) -> tuple[int, ...]:
    v = _seq(v)
    for x in v:
        if type(x) is not int:
            raise _Bad
    return v if type(v) is tuple else tuple(v)


def _check_int_pairs(v: Any) -> tuple[tuple[int, int], ...]:
    v = _seq(v)
    out = []
    for pair in v:
        if not isinstance(pair, (tuple, list)) or len(pair) != 2:
            raise _Bad
        a, b = pair
        if type(a) is not int or type(b) is not int:
            raise _Bad
        out.append(pair if type(pair) is tuple else (a, b))
    return tuple(out)


def _check_bools(v: Any) -> tuple[bool, ...]:
    v = _seq(v)
    if not set(map(type, v)) <= {bool}:
        raise _Bad
    return v if type(v) is tuple else tuple(v)


_OPTIONAL_FLOAT = frozenset({float, int, type(None)})


def _check_optional_floats(v: Any) -> tuple[float | None, ...]:
    """Checker of a tuple of optional floats (a view's cell ages: None, never seen), in
    one pass over the item types and one over the values where they are plain floats,
    ints and None (what msgpack gives); the same rules as `_check_float` on every number
    (no bools, finite; ints become floats)."""
    v = _seq(v)
    kinds = set(map(type, v))
    if not kinds <= _OPTIONAL_FLOAT:  # a float subclass, or something to refuse: item by item
        return tuple([None if x is None else _check_float(x) for x in v])
    if not all(map(math.isfinite, [x for x in v if x is not None] if type(None) in kinds
                   else v)):
        raise _Bad
    if int in kinds:
        return tuple(None if x is None else float(x) for x in v)
    return v if type(v) is tuple else tuple(v)


def _float_rows(width: int | None) -> Check:
    """Checker of a tuple of floats (width None) or of fixed-width float rows (points,
    poses), vectorised: numbers only (ints become floats; no bools, no strings), finite."""
    def check(v: Any) -> tuple[Any, ...]:
        v = _seq(v)
        if len(v) == 0:
            return ()
        try:
            a = np.array(v)
        except (ValueError, TypeError):
            raise _Bad from None
        if a.dtype.kind not in "if" or a.ndim != (1 if width is None else 2) \
                or (width is not None and a.shape[1] != width):
            raise _Bad
        a = a.astype(float)
        if not np.isfinite(a).all():
            raise _Bad
        return tuple(a.tolist()) if width is None else tuple(map(tuple, a.tolist()))

    return check


def _fixed(v: Any, items: tuple[Check, ...]) -> tuple[Any, ...]:
    v = _seq(v)
    if len(v) != len(items):
        raise _Bad
    return tuple([check(x) for check, x in zip(items, v)])


# the header every coalition packet's wire fields start with (`radio_head` reads them)
_HEAD = tuple(f.name for f in fields(RadioHeader))
_SENDER, _POSITION = _HEAD.index("sender"), _HEAD.index("position")


@dataclass(frozen=True)
class _Schema:
    cls: type[Any]
    names: tuple[str, ...]
    checks: tuple[Check, ...]
    radio: bool  # a coalition packet: its fields start with RadioHeader's (`radio_head`)


def _schema(cls: type[Any]) -> _Schema:
    hints = get_type_hints(cls, include_extras=True)
    names = tuple(f.name for f in fields(cls))
    return _Schema(cls, names, tuple(_checker(hints[n]) for n in names),
                   issubclass(cls, RadioHeader) and names[:len(_HEAD)] == _HEAD)


_BY_TAG: dict[str, _Schema] = {cls.TAG: _schema(cls) for cls in MESSAGE_TYPES}
_BY_TYPE: dict[type[Any], _Schema] = {s.cls: s for s in _BY_TAG.values()}


def register_message(cls: type[Any]) -> type[Any]:
    """Teach the codec one more message type: a dataclass with a unique `TAG` whose fields
    are of the types the built-in messages use (an algorithm of one's own registers its
    packet, a `RadioHeader` subclass, so: swarm.coalition.registry). Usable as a class
    decorator; ValueError if the tag is taken or a field's type cannot be checked."""
    tag = getattr(cls, "TAG", None)
    if not isinstance(tag, str) or not tag:
        raise ValueError(f"register_message: {cls.__name__} has no TAG")
    known = _BY_TAG.get(tag)
    if known is not None and known.cls is not cls:
        raise ValueError(f"register_message: tag {tag!r} is taken by {known.cls.__name__}")
    try:
        schema = _schema(cls)
    except TypeError as err:
        raise ValueError(f"register_message: {cls.__name__}: {err}") from None
    _BY_TAG[tag], _BY_TYPE[cls] = schema, schema
    return cls


def encode(msg: Message) -> bytes:
    """msgpack bytes of `msg`; ValueError if a field breaks its type (or the size guard)."""
    schema = _BY_TYPE.get(type(msg))
    if schema is None:
        raise ValueError(f"encode: {type(msg).__name__} is not a wire message")
    values = []
    for name, check in zip(schema.names, schema.checks):
        try:
            values.append(check(getattr(msg, name)))
        except _Bad:
            raise ValueError(f"encode: {type(msg).__name__}.{name} = "
                             f"{getattr(msg, name)!r} is not a valid wire value") from None
    try:
        data: bytes = msgpack.packb([SCHEMA, schema.cls.TAG, values], use_bin_type=True)
    except (TypeError, ValueError, OverflowError) as err:  # in a field the reader checks
        raise ValueError(f"encode: {type(msg).__name__} holds a value msgpack cannot "
                         f"carry ({err})") from None
    if len(data) > MAX_SIZE:
        raise ValueError(f"encode: {type(msg).__name__} is {len(data)} bytes, "
                         f"over the {MAX_SIZE}-byte limit")
    return data


def _no_ext(code: int, data: bytes) -> Any:
    raise ValueError(f"msgpack extension type {code} is not allowed")


def _unpack(data: bytes) -> Any:
    return msgpack.unpackb(data, raw=False, use_list=False, strict_map_key=True,
                           ext_hook=_no_ext, timestamp=0)


def decode(data: Any, drops: DropCounter | None = None) -> Message | None:
    """The message in `data`, or None with one drop counted (in `drops`, else `DROPS`)."""
    env = unpack(data)
    reason_or_msg = env if isinstance(env, str) else decode_envelope(env)
    if isinstance(reason_or_msg, str):
        (DROPS if drops is None else drops).add(reason_or_msg)
        return None
    return reason_or_msg


def unpack(data: Any) -> tuple[Any, ...] | str:
    """The msgpack envelope `(version, tag, values)` in `data`, its fields not yet checked,
    or the reason it is refused (as `decode` counts it). Unpacking is done once: a receiver
    reads the header (`radio_head`) and then checks the fields (`decode_envelope`) of one
    envelope."""
    if not isinstance(data, (bytes, bytearray, memoryview)):
        return "not_bytes"
    if len(data) > MAX_SIZE:
        return "oversized"
    try:
        obj = _unpack(bytes(data))
    except (ValueError, TypeError, msgpack.UnpackException):
        # msgpack's errors (truncated, extra data, bad format, too deep) are ValueErrors or
        # UnpackExceptions; an unhashable map key is a TypeError; _no_ext a ValueError
        return "malformed"
    if not (isinstance(obj, tuple) and len(obj) == 3):
        return "envelope"
    return obj


def radio_head(env: tuple[Any, ...]) -> tuple[str, str, int, float, float] | None:
    """(run, team, sender, x, y) of an unpacked coalition packet (any registered
    `RadioHeader` type: the wire lists the header's fields first), read without checking the
    rest (its chains are the costly part), or None if `env` is not plainly one. For a
    receiver's cheap tests (echo, neighbour, range) before `decode_envelope`, which still
    checks everything it accepts."""
    version, tag, values = env
    schema = _BY_TAG.get(tag) if isinstance(tag, str) else None
    if version != SCHEMA or schema is None or not schema.radio or not isinstance(values, tuple) \
            or len(values) != len(schema.names):
        return None
    run, team, sender, xy = values[0], values[1], values[_SENDER], values[_POSITION]
    if not (type(run) is str and type(team) is str and type(sender) is int
            and type(xy) is tuple and len(xy) == 2):
        return None
    x, y = xy
    if type(x) not in (float, int) or type(y) not in (float, int):
        return None
    return run, team, sender, float(x), float(y)


def decode_envelope(env: tuple[Any, ...]) -> Message | str:
    """The message of an unpacked envelope (`unpack`), every field checked, or the reason
    it is refused."""
    version, tag, values = env
    if type(version) is not int or version != SCHEMA:
        return "version"
    schema = _BY_TAG.get(tag) if isinstance(tag, str) else None
    if schema is None:
        return "unknown_tag"
    if not isinstance(values, tuple) or len(values) != len(schema.names):
        return "fields"
    try:
        checked = [check(v) for check, v in zip(schema.checks, values)]
    except _Bad:
        return "types"
    try:
        msg: Message = schema.cls(**dict(zip(schema.names, checked)))
    except ValueError:
        return "values"
    return msg
