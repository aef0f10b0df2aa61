"""The emulated rig through the real transports: virtual CAN, SLCAN over a pty, serial ptys, faults."""

from __future__ import annotations

import json
import threading
import time
import tomllib

import can
import cantools
import numpy as np
import pynmea2
import pytest
import serial

from conftest import wait_until
from fieldlog.cli import main
from fieldlog.errors import FieldlogError
from fieldlog.profiles import PROFILE_DIR
from fieldlog.rig.emulator import EmulatedRig, running_rig
from fieldlog.rig.faults import Faults
from fieldlog.rig.pty import PtyPort
from fieldlog.rig.slcan import SlcanAdapter

DB = cantools.database.load_file(str(PROFILE_DIR / "force_transmitter.dbc"))
FORCE_ID = DB.get_message_by_name("FORCE_DATA").frame_id
HB_ID = DB.get_message_by_name("FT3D_HEARTBEAT").frame_id
PROFILE = tomllib.loads((PROFILE_DIR / "emulated.toml").read_text())
ACCEL_MAP = {c["signal"]: c for c in PROFILE["sources"][1]["channels"]}


def crc16_ccitt_false(data: bytes) -> int:
    crc = 0xFFFF
    for b in data:
        crc ^= b << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


def parse_daq(buf: bytes):
    """An independent parser of the documented DAQ frame: returns frames, junk bytes, bad frames."""
    frames, junk, bad, i = [], 0, 0, 0
    while True:
        j = buf.find(b"\xa5\x5a", i)
        if j < 0:
            junk += len(buf) - i
            return frames, junk, bad
        junk += j - i
        if j + 57 > len(buf):
            junk += len(buf) - j
            return frames, junk, bad
        fr = buf[j:j + 57]
        if fr[2] != 52 or crc16_ccitt_false(fr[2:55]) != int.from_bytes(fr[55:57], "big"):
            bad += 1
            junk += 1
            i = j + 1
            continue
        frames.append((int.from_bytes(fr[3:7], "little"), np.frombuffer(fr[7:55], "<i2").reshape(8, 3)))
        i = j + 57


class Drain(threading.Thread):
    """Read a serial port into a buffer until stopped; reopen after the device goes away."""

    def __init__(self, path: str) -> None:
        super().__init__(daemon=True)
        self.path, self.buf, self.errors, self.opens = path, bytearray(), 0, 0
        self.stop = threading.Event()

    def run(self) -> None:
        port = None
        while not self.stop.is_set():
            if port is None:
                try:
                    port = serial.Serial(self.path, timeout=0.02)
                    self.opens += 1
                except (serial.SerialException, OSError):
                    time.sleep(0.02)
                    continue
            try:
                # read what is there: pyserial drops what one read() collected if the device goes away
                self.buf += port.read(max(1, port.in_waiting))
            except (serial.SerialException, OSError):
                self.errors += 1
                port.close()
                port = None
        if port is not None:
            port.close()


def _quantized_force(rig, idx):
    phys = rig.physics.samples("force", int(idx.min()), int(idx.max()) + 1)[idx - idx.min()]
    # draft = -Fy, side = Fx, vertical = Fz; 0.5 N per bit (force_transmitter.dbc)
    return np.column_stack([-np.round(-phys[:, 0] / 0.5) * 0.5, np.round(phys[:, 1] / 0.5) * 0.5,
                            np.round(phys[:, 2] / 0.5) * 0.5])


def _collect_can(bus, until: threading.Event, out: list) -> threading.Thread:
    def loop():
        while not until.is_set():
            m = bus.recv(0.05)
            if m is not None:
                out.append(m)
        while (m := bus.recv(0.05)) is not None:
            out.append(m)
    th = threading.Thread(target=loop, daemon=True)
    th.start()
    return th


def _virtual_bus_run(rig) -> list:
    """Every message on the rig's virtual bus while the rig runs to its end."""
    bus = can.Bus(interface="virtual", channel=rig.ports["can_channel"])
    got, done = [], threading.Event()
    th = _collect_can(bus, done, got)
    with rig:
        assert rig.wait(10)
        done.set()
        th.join(5)
    bus.shutdown()
    return got


def test_virtual_can_frames_decode_to_the_physics():
    rig = EmulatedRig(treatment="y_vibration", seed=3, speedup=5, duration_s=2.0, wait_for=["can_channel"])
    got = _virtual_bus_run(rig)
    data = [m for m in got if m.arbitration_id == FORCE_ID]
    hb = [m for m in got if m.arbitration_id == HB_ID]
    assert len(data) == 2001 and len(hb) == 3              # samples 0..2000 at 1 kHz; heartbeat at 0, 1, 2 s
    dec = [DB.decode_message(FORCE_ID, m.data, decode_choices=False) for m in data]
    counters = np.array([d["Counter"] for d in dec])
    assert np.array_equal(counters, np.arange(2001) % 256)
    values = np.array([[-d["Fy"], d["Fx"], d["Fz"]] for d in dec])
    np.testing.assert_array_equal(values, _quantized_force(rig, np.arange(2001)))
    assert DB.decode_message(HB_ID, hb[0].data)["NmtState"] == "operational"
    sent = rig.sent("can_channel")
    assert np.array_equal(sent["index"], np.arange(2001)) and sent["delivered"].all()
    np.testing.assert_array_equal(rig.expected("force", np.arange(2001)), values)


def test_slcan_over_pty_with_python_can():
    rig = EmulatedRig("emulated_slcan", treatment="traditional", seed=4, speedup=2, duration_s=1.5,
                      wait_for=["slcan"])
    with rig:
        bus = can.Bus(interface="slcan", channel=rig.ports["slcan"], bitrate=500000, sleep_after_open=0)
        got, done = [], threading.Event()
        th = _collect_can(bus, done, got)
        assert rig.wait(10)
        # every frame the adapter accepted has been read (the client reads one byte per call)
        accepted = int(rig.sent("slcan")["accepted"].sum())
        wait_until(lambda: sum(m.arbitration_id == FORCE_ID for m in list(got)) >= accepted)
        done.set()
        th.join(5)
        assert bus.get_version(1.0) == (10, 13)
        assert bus.get_serial_number(1.0) == "FL01"
        bus.shutdown()
    assert rig.adapter.bitrate == 500000 and "O" in rig.adapter.commands
    sent = rig.sent("slcan")
    data = [m for m in got if m.arbitration_id == FORCE_ID]
    # the run started when the client had opened the adapter: every frame went out and arrived, in order
    acc = sent["index"][sent["accepted"]]
    assert np.array_equal(acc, np.arange(1501)) and len(data) == len(acc)
    dec = [DB.decode_message(FORCE_ID, m.data, decode_choices=False) for m in data]
    assert np.array_equal([d["Counter"] for d in dec], acc % 256)
    values = np.array([[-d["Fy"], d["Fx"], d["Fz"]] for d in dec])
    np.testing.assert_array_equal(values, _quantized_force(rig, acc))


def test_slcan_protocol_answers():
    port = PtyPort("slcan", __import__("tempfile").mkdtemp())
    ad = SlcanAdapter(port)
    s = serial.Serial(str(port.path), timeout=0.2)

    def ask(cmd: bytes) -> bytes:
        s.write(cmd)
        got = bytearray()

        def answered() -> bool:                            # every answer ends with CR or BEL
            ad.service()
            got.extend(s.read(s.in_waiting))
            return got[-1:] in (b"\r", b"\x07")

        wait_until(answered, timeout_s=5, poll_s=0.005)
        return bytes(got)

    assert ask(b"V\r") == b"V1013\r"
    assert ask(b"N\r") == b"NFL01\r"
    assert ask(b"S6\r") == b"\r" and ad.bitrate == 500000
    assert ask(b"C\r") == b"\x07"                          # already closed
    assert ask(b"t1230\r") == b"\x07"                      # cannot send while closed
    assert ask(b"O\r") == b"\r" and ad.is_open
    assert ask(b"O\r") == b"\x07"
    assert ask(b"S4\r") == b"\x07"                         # bitrate only while closed
    assert ask(b"Z1\r") == b"\r"
    assert ask(b"t12321122\r") == b"z\r" and ad.transmitted[-1] == (0x123, False, b"\x11\x22")
    assert ask(b"T1234567811A\r") == b"Z\r"
    assert ad.send_frame(0x181, bytes([1, 2, 3]), t_run_ms=1234)
    assert s.read(16) == b"t1813010203" + b"04D2" + b"\r"  # with the time stamp (ms, hex)
    ad.set_flags(0x80)
    assert ask(b"F\r") == b"F80\r" and ask(b"F\r") == b"F00\r"
    assert ask(b"?\r") == b"\x07"
    s.close()
    port.close()


def test_daq_and_gnss_ptys():
    rig = EmulatedRig(treatment="x_vibration", seed=5, speedup=5, duration_s=3.0, wait_for=["daq", "gnss"])
    d, g = Drain(rig.ports["daq"]), Drain(rig.ports["gnss"])
    d.start(), g.start()
    wait_until(lambda: d.opens and g.opens)
    with rig:
        assert rig.wait(10)
        # the readers have it all: every byte handed to the ptys (pending alone can read 0 while the last
        # bytes are still in the kernel's buffers on a loaded machine)
        wait_until(lambda: rig.pending("daq") == rig.pending("gnss") == 0
                   and len(d.buf) >= rig.written("daq") and len(g.buf) >= rig.written("gnss"))
        d.stop.set(), g.stop.set()
        d.join(2), g.join(2)
    frames, junk, bad = parse_daq(bytes(d.buf))
    assert junk == 0 and bad == 0
    counters = np.array([c for c, _ in frames])
    n_frames = (3 * 5120 + 1) // 8
    assert np.array_equal(counters, 8 * np.arange(n_frames))
    counts = np.concatenate([v for _, v in frames])
    phys = rig.physics.samples("accel", 0, 8 * n_frames)
    # x: ch1 with sign -1; y: ch0; z: ch2; 0.05 m/s^2 per count (emulated.toml)
    for ax, sig in ((0, "ch1"), (1, "ch0"), (2, "ch2")):
        m = ACCEL_MAP[sig]
        expected = np.clip(np.round(m["sign"] * phys[:, ax] / m["scale"]), -32768, 32767)
        np.testing.assert_array_equal(counts[:, int(sig[2])], expected)
    # the x vibration (869 m/s^2 at 94 Hz) is on ch1, inverted
    assert np.abs(counts[:, 1]).max() * 0.05 > 700 and np.abs(counts[:, 0]).max() * 0.05 < 200
    lines = bytes(g.buf).decode("ascii").split("\r\n")
    assert lines[-1] == ""
    msgs = [pynmea2.parse(s, check=True) for s in lines[:-1]]
    gga = [m for m in msgs if m.sentence_type == "GGA"]
    assert len(gga) == 31 and len(msgs) == 93
    truth = rig.physics.samples("gnss", 0, 31)
    np.testing.assert_allclose([m.latitude for m in gga], truth[:, 0], atol=2e-8)
    np.testing.assert_allclose([m.longitude for m in gga], truth[:, 1], atol=2e-8)
    # the NMEA time is the run clock from the rig's start: fix k at start + k / 10 s
    t0 = gga[0].timestamp
    assert t0.hour * 3600 + t0.minute * 60 + t0.second + t0.microsecond / 1e6 == pytest.approx(
        (rig.start_ns / 1e9) % 86400, abs=0.011)


def test_bit_errors_and_garbage_are_rejected_and_counted():
    faults = "bit_error_rate=3e-5,drop_byte_rate=1e-4,garbage_every_s=0.5,garbage_bytes=40"
    rig = EmulatedRig(treatment="traditional", seed=6, speedup=5, duration_s=3.0, wait_for=["daq"], faults=faults)
    d = Drain(rig.ports["daq"])
    d.start()
    wait_until(lambda: d.opens)
    with rig:
        assert rig.wait(10)
        wait_until(lambda: rig.pending("daq") == 0 and len(d.buf) >= rig.written("daq"))   # every byte handed to the pty
        d.stop.set()
        d.join(2)
    frames, junk, bad = parse_daq(bytes(d.buf))
    sent = rig.sent("daq")
    clean = sent["index"][sent["delivered"] & ~sent["corrupted"]]
    hit = sent["index"][sent["corrupted"]]
    assert hit.size >= 10                                    # ~110 kB: ~26 flipped bits, ~11 lost bytes
    got = np.array([c for c, _ in frames])
    assert set(got) >= set(clean)                           # every clean frame survives the garbage
    assert not set(got) & set(hit) - set(clean)             # no corrupted frame passes its CRC
    garbage = [e for e in rig.faults_log if e["port"] == "daq" and e["kind"] == "garbage"]
    # bursts at 0.5, 1.0, ... s; the one at 3.0 s falls on the end of the run and comes out only if the
    # rig's last chunk reaches it (it depends on the wall-clock chunking under load)
    assert [round(e["t_run_s"], 3) for e in garbage][:5] == [0.5, 1.0, 1.5, 2.0, 2.5] and len(garbage) in (5, 6)
    # every byte the parser skipped is garbage or a corrupted frame as it went out (a dropped byte
    # makes that frame 56 bytes long): the rejected bytes are counted exactly
    cor = sent["corrupted"] & sent["delivered"]
    assert len(got) == clean.size
    assert junk == 40 * len(garbage) + int(np.sum(sent["wire_end"][cor] - sent["wire_start"][cor]))
    assert np.any(sent["wire_end"][cor] - sent["wire_start"][cor] == 56)     # a frame that lost a byte
    assert bad >= hit.size - 3                               # a frame whose sync was hit has no bad CRC


def test_unplug_closes_and_reopens_the_pty():
    faults = Faults.parse("unplug_at_s=1.0,unplug_s=1.0,unplug=daq")
    rig = EmulatedRig(treatment="traditional", seed=7, speedup=4, duration_s=3.0, wait_for=["daq"], faults=faults)
    d = Drain(rig.ports["daq"])
    d.start()
    wait_until(lambda: d.opens)
    with rig:
        assert rig.wait(10)
        wait_until(lambda: rig.pending("daq") == 0 and len(d.buf) >= rig.written("daq"))   # every byte handed to the pty
        d.stop.set()
        d.join(2)
    assert d.errors >= 1 and d.opens >= 2                   # the read failed, the link came back
    kinds = [(e["kind"], round(e["t_run_s"], 1)) for e in rig.faults_log if e["port"] == "daq"]
    assert kinds[0][0] == "unplug" and kinds[1][0] == "replug"
    # at the first tick (10 ms wall = 40 ms run, plus scheduling on a busy machine) after 1 s and 2 s
    assert 1.0 <= kinds[0][1] <= 1.2 and 2.0 <= kinds[1][1] <= 2.2
    frames, junk, bad = parse_daq(bytes(d.buf))
    got = np.array([c for c, _ in frames])
    sent = rig.sent("daq")
    assert np.array_equal(got, sent["index"][sent["delivered"]])
    gap = np.diff(got).max()
    # one second of samples missing, plus what passed while the reader reopened the port
    assert 5120 - 64 <= gap <= 1.5 * 5120
    assert junk <= 57 and bad == 0                          # at most a frame cut by the unplug


def test_can_error_frames_and_bus_bit_errors():
    rig = EmulatedRig(treatment="traditional", seed=8, speedup=5, duration_s=2.0, wait_for=["can_channel"],
                      faults="error_frames_per_s=4,bit_error_rate=1e-4,targets=can")
    got = _virtual_bus_run(rig)
    errors = [m for m in got if m.is_error_frame]
    data = [m for m in got if not m.is_error_frame and m.arbitration_id == FORCE_ID]
    scheduled = [e for e in rig.faults_log if e["kind"] == "error_frame"]
    assert len(scheduled) == 8
    # a 111-bit frame is hit with probability 1.1 %: ~22 more error frames, each followed by a retry
    assert 8 + 5 < len(errors) < 8 + 50
    assert len(data) == 2001                                 # the retransmissions: no data frame lost
    assert np.array_equal([DB.decode_message(FORCE_ID, m.data)["Counter"] for m in data], np.arange(2001) % 256)


def test_silent_unplug_of_the_virtual_bus():
    rig = EmulatedRig(treatment="traditional", seed=9, speedup=5, duration_s=2.0, wait_for=["can_channel"],
                      faults="unplug_at_s=0.5,unplug_s=0.5,unplug=can,unplug_mode=silent")
    got = _virtual_bus_run(rig)
    counters = [DB.decode_message(FORCE_ID, m.data)["Counter"] for m in got if m.arbitration_id == FORCE_ID]
    sent = rig.sent("can_channel")
    assert len(counters) == sent["delivered"].sum()
    assert 2001 - len(counters) == pytest.approx(500, abs=60)   # half a second at 1 kHz


def test_faults_parse():
    f = Faults.parse("bit_error_rate=1e-5,garbage_every_s=5,unplug_at_s=20,unplug_s=3,error_frames_per_s=1,"
                     "unplug=daq+gnss,targets=all")
    assert f.unplug == ("daq", "gnss") and "can" in f.targets and f.error_frames_per_s == 1.0
    assert Faults.parse(str(f)) == f and not Faults.parse(None)
    assert list(f.garbage_times(4.0, 15.0)) == [5.0, 10.0, 15.0]
    for bad in ("nonsense=1", "bit_error_rate=x", "unplug=usb", "garbage_bytes=0", "oops"):
        with pytest.raises(FieldlogError):
            Faults.parse(bad)


def test_rig_cli_and_ports_file(tmp_path, capsys):
    pf = tmp_path / "rig.json"
    assert main(["rig", "--duration", "0.5", "--speedup", "5", "--json", "--ports-file", str(pf)]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert set(doc["ports"]) == {"can_channel", "slcan", "daq", "gnss"}
    assert not pf.exists()                                  # removed when the rig stops
    with EmulatedRig(speedup=5) as rig:
        rig.announce(pf)
        found = running_rig(pf)
        assert found["ports"] == rig.ports and found["pid"] > 0
    assert main(["rig", "--faults", "unplug=usb"]) == 2


def test_the_run_clock_waits_for_a_slow_reader_and_runs_on_past_a_stopped_one(monkeypatch):
    """A reader a pty's worth behind holds the paced run clock: as long as it takes bytes (a loaded
    machine), for as long as it takes; once it takes none for 5 s it has stopped reading, and the rig
    runs on (one overrun counted)."""
    import types

    import fieldlog.rig.emulator as E

    class Port:                           # a pty whose reader is behind: bytes wait in the backlog
        backlog, written_bytes = 4096, 0

    now = {"t": 100.0}
    monkeypatch.setattr(E, "time", types.SimpleNamespace(monotonic=lambda: now["t"], time_ns=time.time_ns))
    rig = EmulatedRig(treatment="traditional", speedup=10.0, wait_for=())
    ptys = rig._ptys
    try:
        rig._set_t0()
        port = Port()
        rig._ptys = {"daq": port}
        t, held_at = 1.0, rig.start_ns + 1_000_000_000
        for _ in range(100):              # 10 s of wall time, the reader taking a few bytes every 0.1 s
            now["t"] += 0.1
            port.written_bytes += 64
            rig._pace(t)
            assert rig.clock._lim[-1] == held_at       # held where the rig is: not a byte lost
        assert rig.stats["reader_overruns"] == 0
        for _ in range(55):               # then 5.5 s without a byte taken
            now["t"] += 0.1
            rig._pace(t)
        assert rig.stats["reader_overruns"] == 1
        assert rig.clock._lim[-1] > held_at              # it runs on, as a device whose reader stopped
    finally:
        rig._ptys = ptys
        rig.stop()
