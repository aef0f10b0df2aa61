"""One recorded message's payload -> its values: the protobuf messages fieldlog writes, checked.

The reader (:mod:`fieldlog.store.reader`), the replay of a recording (:mod:`fieldlog.ingest.replay`)
and the rebuild of decoded data (:mod:`fieldlog.ingest.rebuild`) parse payloads here, so a damaged
message is the same :class:`~fieldlog.errors.RecordingError` wherever it is met.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from fieldlog.errors import RecordingError, clip
from fieldlog.store import layout as L

__all__ = ["decode_payload", "can_columns", "log_level", "parse_can_batch", "parse_block_clock", "parse_marker", "parse_log"]


def decode_payload(cls: Any, payload: bytes | memoryview, what: str = "") -> Any:
    """A protobuf message of class ``cls`` from ``payload``.

    Raises
    ------
    RecordingError
        The bytes are not a ``cls`` (a damaged message; the text says which kind).
    """
    from google.protobuf.message import DecodeError

    try:
        return cls.FromString(bytes(payload))
    except (DecodeError, ValueError) as exc:
        raise RecordingError(f"a {what or cls.DESCRIPTOR.full_name} message does not decode "
                             f"({type(exc).__name__}: {clip(str(exc))})") from None


def can_columns(m: Any, what: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A ``CanFrames`` message's t_ns, ids, flags, dlc columns, each checked to hold ``count`` values."""
    c = int(m.count)
    cols = []
    for name, dt in (("t_ns", L.DT_TIME), ("id", L.DT_ID), ("flags", L.DT_U8), ("dlc", L.DT_U8)):
        raw = getattr(m, name)
        if len(raw) != c * dt.itemsize:
            raise RecordingError(f"{what}: {len(raw)} bytes of {name} for {c} frames")
        cols.append(np.frombuffer(raw, dt))
    return cols[0], cols[1], cols[2], cols[3]


def parse_can_batch(payload: bytes | memoryview) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, bytes]:
    """A ``CanFrames`` payload as the columns it was written from: t_ns, ids, flags, dlc, data."""
    from fieldlog.store.schemas.fieldlog_pb2 import CanFrames

    m = decode_payload(CanFrames, payload)
    t, ids, flags, dlc = can_columns(m, "a CanFrames message")
    return t.copy(), ids.copy(), flags.copy(), dlc.copy(), bytes(m.data)


def parse_block_clock(payload: bytes | memoryview) -> tuple[int, float, int, int]:
    """A ``SignalBlock`` payload's sample clock: (t0_ns, period_ns, first_index, n_samples)."""
    from fieldlog.store.schemas.fieldlog_pb2 import SignalBlock

    b = decode_payload(SignalBlock, payload)
    return int(b.t0_ns), float(b.period_ns), int(b.first_index), int(b.n_samples)


def parse_marker(payload: bytes | memoryview) -> tuple[int, str, str, str, int]:
    """A ``Marker`` payload: (t_ns, kind, label, source, end_ns)."""
    from fieldlog.store.schemas.fieldlog_pb2 import Marker

    m = decode_payload(Marker, payload)
    return int(m.t_ns), m.kind, m.label, m.source, int(m.end_ns)


def log_level(m: Any) -> str:
    """A ``foxglove.Log`` message's level by name (``"info"``), or ``"level N"`` for a number without one."""
    from foxglove_schemas_protobuf.Log_pb2 import Log

    try:
        return Log.Level.Name(m.level).lower()
    except ValueError:
        return f"level {int(m.level)}"


def parse_log(payload: bytes | memoryview) -> tuple[int, str, str]:
    """A ``foxglove.Log`` payload: (t_ns, level, message)."""
    from foxglove_schemas_protobuf.Log_pb2 import Log

    m = decode_payload(Log, payload)
    return int(m.timestamp.ToNanoseconds()), log_level(m), m.message
