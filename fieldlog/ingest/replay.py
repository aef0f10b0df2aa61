"""The logger's records again: a recording's raw messages fed to the profile pipelines in file order.

``fieldlog redecode`` (a new DBC) and ``fieldlog recover`` (the decoded signals a crash left
behind) both decode a recording's raw data again with the one decoder
(:mod:`fieldlog.decode.pipeline`), as the logger met it: every raw CAN batch and serial read, in
the order it was written, with the transport gaps (the ``gap`` markers of a source) and the
dropped records (the logger's log line) at the places the logger saw them.  So with the
recording's own profile and DBC the pipelines give back what the logger decoded, sample for
sample.

Example
-------
>>> from fieldlog.ingest.replay import Replayer            # doctest: +SKIP
>>> rp = Replayer({"force": pipe})                          # doctest: +SKIP
>>> walk(path, lambda cid, t, payload, *_: rp.message(scan.channels[cid]["topic"], payload), scan=scan)  # doctest: +SKIP
"""

from __future__ import annotations

from typing import Any, Mapping

from fieldlog.decode.pipeline import COUNTER_GAP_LABEL
from fieldlog.ingest.logger import dropped_source
from fieldlog.records import CanRecord, SerialRecord
from fieldlog.store import layout as L

__all__ = ["Replayer"]


class Replayer:
    """Feed a recording's raw messages to pipelines by source name (``{source: SourcePipeline}``).

    :meth:`message` takes every message of the recording in file order (others are ignored); a
    source's raw CAN frames or serial bytes go to its pipeline, a transport ``gap`` marker of the
    source flushes it and announces the gap, a "records dropped" log line announces one.
    """

    def __init__(self, pipes: Mapping[str, Any]) -> None:
        self.pipes = dict(pipes)
        self.can = {L.can_topic(name): name for name, p in self.pipes.items() if p.kind == "can"}
        self.serial = {L.serial_topic(name): name for name, p in self.pipes.items() if p.kind != "can"}
        self.records = {name: 0 for name in self.pipes}

    @property
    def topics(self) -> set[str]:
        """The raw topics fed (the markers and log are read too)."""
        return set(self.can) | set(self.serial)

    def message(self, topic: str, payload: Any) -> None:
        from fieldlog.store.payload import decode_payload, parse_can_batch, parse_log, parse_marker

        name = self.can.get(topic)
        if name is not None:
            t_ns, ids, flags, dlc, data = parse_can_batch(payload)
            self.records[name] += 1
            self.pipes[name].handle(CanRecord(name, t_ns, ids, flags, dlc, data))
            return
        name = self.serial.get(topic)
        if name is not None:
            from fieldlog.store.schemas.fieldlog_pb2 import SerialChunk

            m = decode_payload(SerialChunk, payload)
            self.records[name] += 1
            self.pipes[name].handle(SerialRecord(name, int(m.t_ns), int(m.offset), bytes(m.data)))
            return
        if topic == L.TOPIC_MARKERS:
            _t, kind, label, source, _end = parse_marker(payload)
            if kind == "gap" and source in self.pipes and not label.endswith(COUNTER_GAP_LABEL):
                self.pipes[source].flush()             # a transport gap, as the logger met it
                self.pipes[source].on_gap()
        elif topic == L.TOPIC_LOG:
            who = dropped_source(parse_log(payload)[2])
            if who in self.pipes:
                self.pipes[who].on_gap()               # records were dropped before the next one

    def finish(self) -> None:
        """The end of the recording: every pipeline writes what it holds."""
        for p in self.pipes.values():
            p.flush(final=True)
