"""SIGKILL the recorder 1, 3 and 10 s (run time) after the start, recover: every raw and decoded sample
the logger had handed to the writer more than the flush interval before the kill is there, including
in the first second (device-clock warm-up).

The recorder runs the emulated rig (at 2x and 4x speed for the 3 s and 10 s kills, in real time for the
first second) with a 0.25 s flush interval and a status every 0.1 run-s; the statuses say what the logger
had handed to the writer and when (on a loaded machine the logger lags the rig's clock, so the rig's
clock alone cannot say what must be on disk); recover decodes again, from the raw frames and bytes with
the attached profile and DBC, what the crash left undecoded.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import fieldlog
from fieldlog.decode.frames import FrameDecoder
from fieldlog.profiles import load_profile
from fieldlog.ingest.rebuild import recover_run as recover
from test_record_process import REPO, SEED, expected_accel

FLUSH_S = 0.25
SLACK_S = 0.5             # wall seconds a flush may come late on a loaded machine (the writer thread waits its turn)

CHILD = f"""
import sys, threading, time
from fieldlog.commands.record import record

LOCK = threading.Lock()

def say(*words):
    # one write per line, under a lock: print() writes the words and the newline apart, and two
    # threads print here
    with LOCK:
        sys.stdout.write(" ".join(map(str, words)) + "\\n")
        sys.stdout.flush()

def tell(rig):
    # the run clock as the rig keeps it: paced, it waits for a loaded machine, so the parent kills
    # at a run time the devices have reached, not at a wall time
    def loop():
        while True:
            say("T", rig.t_run_s)
            time.sleep(0.02)
    threading.Thread(target=loop, daemon=True).start()

def status(rows):
    # what the logger had handed to the writer by now (the DAQ's frames, the force's decoded frames):
    # more than a flush interval later it must be on disk, however far the logger lags the rig
    by = {{r["name"]: r for r in rows}}
    say("S", time.monotonic(), by["accel"]["frames"], by["force"].get("decoded", 0))

record("emulated", sys.argv[1], {{"treatment": "traditional", "replicate": 3}}, duration_s=120.0,
       speedup=float(sys.argv[2]), seed={SEED}, live=False, keys=False, flush_interval_s={FLUSH_S},
       status_interval_s=0.1, on_start=tell, on_status=status)
"""


def _kill_after(tmp_path: Path, run_s: float, speedup: float) -> tuple[Path, float, tuple[int, int]]:
    """Record, SIGKILL once the rig's run clock has reached ``run_s`` and the logger had handed DAQ frames to
    the writer more than ``FLUSH_S + SLACK_S`` before; the .part, that run time (a lower bound of the kill's)
    and (DAQ frames, force frames decoded) handed to the writer at least that long before the kill."""
    out = tmp_path / "runs" / "crash.mcap"
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen([sys.executable, "-c", CHILD, str(out), str(speedup)], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    killed_run_s = -1.0
    handed: list[tuple[float, int, int]] = []     # (monotonic s, DAQ frames, force frames) from the logger

    def on_disk(now: float) -> tuple[int, int]:
        old = [(a, f) for t, a, f in handed if t <= now - FLUSH_S - SLACK_S]
        return max(old, default=(0, 0))

    try:
        while killed_run_s < run_s or on_disk(time.monotonic())[0] == 0:
            line = proc.stdout.readline()
            assert line, proc.stderr.read()
            if line.startswith("T "):
                killed_run_s = float(line.split()[1])   # the clock only grows: the kill comes after this
            elif line.startswith("S "):
                _, t, a, f = line.split()
                handed.append((float(t), int(a), int(f)))
        kill_t = time.monotonic()
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait(10)
    part = Path(str(out) + ".part")
    assert part.exists() and not out.exists()
    return part, killed_run_s, on_disk(kill_t)


@pytest.mark.parametrize("run_s, speedup", [(1.0, 1.0), (3.0, 2.0), (10.0, 4.0)])
def test_sigkill_then_recover_keeps_every_raw_and_decoded_sample_older_than_the_flush_interval(tmp_path, run_s,
                                                                                               speedup):
    part, killed_run_s, (daq_frames, force_frames) = _kill_after(tmp_path, run_s, speedup)
    r = recover(part)
    rec = fieldlog.open(r.output)
    assert rec.complete and rec.verify()["ok"]
    assert killed_run_s >= run_s and daq_frames > 0
    # raw: the DAQ's bytes decode to every frame from the start on, at least every frame the logger had
    # handed to the writer more than a flush interval (and the slack) before the kill
    _t, _off, data = rec.serial_bytes("accel")
    layout = load_profile("emulated").source("accel").frame
    raw_idx = FrameDecoder(layout).feed(data, final=True).sample_index
    assert raw_idx.size >= daq_frames * int(layout.samples_per_frame)
    # decoded: every sample the raw bytes hold, from index 0, with the rig's values
    a = rec.arrays("accel")
    idx = a.index.astype(np.int64)
    np.testing.assert_array_equal(idx, np.arange(idx.size))
    assert np.isin(raw_idx.astype(np.int64), idx).all(), "raw frames without their decoded samples"
    np.testing.assert_allclose(a.values, expected_accel(idx), rtol=1e-6, atol=1e-4)
    # the force transmitter likewise: every raw frame of its message decoded
    f = rec.arrays("force")
    fi = f.index.astype(np.int64)
    frames = rec.can_frames("force")
    n_raw = int(np.count_nonzero(frames.id == 0x181))
    assert fi.size >= n_raw - 1 and fi.size >= force_frames
    np.testing.assert_array_equal(fi, np.arange(fi.size))
    if run_s <= 1.0:                     # the first second: the logger had written no decoded sample yet
        assert r.decoded_rebuilt["accel"]["samples_added"] > 0 and idx.size > 0
    assert r.messages_recovered > 0
