"""What a :class:`~fieldlog.store.reader.Recording` hands out: channel descriptions and decoded arrays."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from fieldlog.errors import RecordingError

__all__ = ["ChannelInfo", "SignalArrays", "CanFrameArrays"]


@dataclass
class ChannelInfo:
    """One MCAP channel: topic, schema name, encoding, message count and channel metadata."""

    id: int
    topic: str
    schema: str
    encoding: str
    messages: int
    metadata: dict[str, str] = field(default_factory=dict)
    first_ns: int | None = None
    last_ns: int | None = None

    def to_dict(self) -> dict[str, Any]:
        return {"topic": self.topic, "schema": self.schema, "encoding": self.encoding, "messages": self.messages,
                "metadata": self.metadata}


@dataclass
class SignalArrays:
    """Decoded samples of one device on its sample clock.

    Attributes
    ----------
    device : str
    t_ns : ndarray of int64, shape (n,)
        Sample times, ns since the Unix epoch (UTC).
    values : ndarray, shape (n, n_channels)
        The samples, in the channels' stored type when they share one (float32 for the force
        and accelerometer channels, and for every recording of layout 1); with mixed types, the
        smallest type that holds them all (float64 beside 64-bit integers: use :meth:`column`
        for the exact values).
    names, units : list of str
        Channel names (with units in the name, e.g. ``draft_N``) and units.
    fs_Hz : float
        Nominal sample rate of the device.
    start_ns : int
        The run start (t = 0 of :attr:`t_s`).
    block_first_index, block_samples : ndarray
        Device counter of each block's first sample and its sample count; :attr:`index` (the
        counter of every sample) and :attr:`gaps` derive from them.
    """

    device: str
    t_ns: np.ndarray
    values: np.ndarray
    names: list[str]
    units: list[str]
    fs_Hz: float
    start_ns: int
    block_first_index: np.ndarray
    block_samples: np.ndarray
    dtypes: list[str] = field(default_factory=list)
    records: np.ndarray | None = None

    @property
    def index(self) -> np.ndarray:
        """Device sample counter of every sample (uint64; built on demand from the blocks)."""
        starts = np.repeat(self.block_first_index.astype(np.int64) - np.concatenate(([0], np.cumsum(self.block_samples)[:-1])),
                           self.block_samples)
        return (starts + np.arange(starts.size, dtype=np.int64)).astype(np.uint64)

    @property
    def t_s(self) -> np.ndarray:
        """Sample times in seconds from the run start (float64)."""
        return (self.t_ns - self.start_ns) / 1e9

    def column(self, name: str) -> np.ndarray:
        """The samples of one channel by name (e.g. ``"draft_N"``), in the type it is stored in."""
        try:
            j = self.names.index(name)
        except ValueError:
            raise RecordingError(f"device {self.device!r} has no channel {name!r}; it has {', '.join(self.names)}") from None
        if self.records is not None:
            return self.records[self.records.dtype.names[j]]
        return self.values[:, j]

    @property
    def gaps(self) -> list[tuple[float, float, int]]:
        """Where the device counter jumps: (t_start_s, t_end_s, missing samples)."""
        if self.block_samples.size < 2:
            return []
        first = self.block_first_index.astype(np.int64)
        expected = first[:-1] + self.block_samples[:-1]
        where = np.flatnonzero(first[1:] != expected)
        ends = np.cumsum(self.block_samples)          # sample position after each block
        t = self.t_s
        return [(float(t[ends[i] - 1]), float(t[ends[i]]), int(first[i + 1] - expected[i])) for i in where]

    def __len__(self) -> int:
        return int(self.t_ns.size)


@dataclass
class CanFrameArrays:
    """Raw CAN frames of one bus: times, ids, flags, payload lengths and zero-padded payloads (n, 64)."""

    bus: str
    t_ns: np.ndarray
    id: np.ndarray
    flags: np.ndarray
    dlc: np.ndarray
    data: np.ndarray

    def __len__(self) -> int:
        return int(self.t_ns.size)
