"""Timing of the table's firmware, measured in the simulator from the harness' pin log (every
port change and UART byte with its simulated time; firmware/README.md): a benchmark, not a test.

It starts firmware/build/foosball_sim on firmware/build/foosball_firmware.elf, drives it with
the host's SerialLink (HELLO, CONFIGURE from firmware/config/hardware.yaml, HOME, ENABLE) and
prints, all in simulated time:

  (a) latency: from the last byte of a SET_TARGETS frame (the pin log's 'R' record) to the
      first rising STEP edge of the axis it set moving, over FRAMES frames that each start
      one axis from standstill (cycling through the 16 axes): p50, p99, max;
  (b) ISR load with all 16 axes at full speed: the fraction of each WINDOW-ms window the
      timing probe PE3 is HIGH (the step ISR running), its worst and mean, and the longest
      single ISR, with the probe's period;
  (c) the sustained step rate of each axis with all 16 moving, at the config's speeds and
      with every axis asked for config/hardware.yaml's slide speed (40 000 steps/s), against
      what the two hardware files need.

For (b) and (c) the channels are CONFIGUREd with a wide position range (the simulated motors
have no end stops), so every axis cruises at its speed limit for a second. The simulation is
paced to real time; if it falls behind, the figures (simulated time) are still exact and the
lag is printed.

usage: python benchmarks/firmware_timing.py [--frames 200] [--window-ms 10] [--keep DIR]
"""

from __future__ import annotations

import argparse
import contextlib
import select
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / 'tests' / 'firmware'))

from pinlog import (  # noqa: E402
    AXES,
    PROBE_BIT,
    PROBE_PORT,
    high_intervals,
    read_pin_log,
    step_events,
    uart_frames,
)

from foosball_bridge.calibration import load_hardware  # noqa: E402
from foosball_bridge.link import LinkState, SerialLink  # noqa: E402
from foosball_bridge.protocol import (  # noqa: E402
    CHANNELS,
    AxisLimits,
    Configure,
    Enable,
    Heartbeat,
    Hello,
    Home,
    MsgType,
    Nack,
    SetTargets,
    Status,
)

BUILD = REPO / 'firmware' / 'build'
SIM, ELF = BUILD / 'foosball_sim', BUILD / 'foosball_firmware.elf'
FIRMWARE_HARDWARE = REPO / 'firmware' / 'config' / 'hardware.yaml'
PROJECT_HARDWARE = REPO / 'config' / 'hardware.yaml'
WIDE = 1_000_000  # steps: the position range of (b) and (c)


class Harness:
    """foosball_sim as a child process: READY, then one-line commands on stdin."""

    def __init__(self, directory: Path, start: list[int]) -> None:
        self.link = directory / 'tty'
        self.pins = directory / 'pins.bin'
        self.process = subprocess.Popen(
            [str(SIM), '--firmware', str(ELF), '--link', str(self.link), '--pins-log',
             str(self.pins), '--start', ','.join(map(str, start))],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
            text=True, bufsize=1)
        ready = self._line()
        if not ready.startswith('READY'):
            raise SystemExit(f'harness: {ready!r}')

    def _line(self, timeout: float = 20.0) -> str:
        if not select.select([self.process.stdout], [], [], timeout)[0]:
            raise SystemExit('harness silent')
        return self.process.stdout.readline().strip()

    def command(self, line: str) -> str:
        self.process.stdin.write(line + '\n')
        self.process.stdin.flush()
        return self._line()

    def records(self) -> np.ndarray:
        self.command('time')  # flushes the pin log
        return read_pin_log(self.pins)

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self.process.stdin.write('quit\n')  # answered by exiting
            self.process.stdin.flush()
        try:
            self.process.wait(timeout=5)
        except subprocess.TimeoutExpired:
            self.process.kill()


def request(link: SerialLink, message, what: str):
    reply = link.send_and_wait(message, 2.0)
    if reply is None:
        raise SystemExit(f'no reply to {what}')
    return reply.message


def set_up(link: SerialLink, limits: dict[int, tuple[AxisLimits, AxisLimits]]) -> None:
    for channel, (slide, spin) in limits.items():
        reply = request(link, Configure(channel, slide, spin), 'CONFIGURE')
        if isinstance(reply, Nack):
            raise SystemExit(f'CONFIGURE {channel} refused: {reply.error_name}')
    request(link, Home(0xFF), 'HOME')
    deadline = time.monotonic() + 60
    while True:
        status = request(link, Heartbeat(), 'HEARTBEAT')
        if isinstance(status, Status) and status.homed == 0xFF and not status.homing:
            break
        if time.monotonic() > deadline:
            raise SystemExit(f'homing did not finish: {status}')
        time.sleep(0.05)
    request(link, Enable(0xFF), 'ENABLE')


def percentiles(values_ns: np.ndarray) -> str:
    us = values_ns / 1000
    return (f'p50 {np.percentile(us, 50):7.1f} us   p99 {np.percentile(us, 99):7.1f} us   '
            f'max {us.max():7.1f} us   (n = {len(us)})')


def latency(link: SerialLink, harness: Harness, limits, frames: int) -> None:
    """(a): each frame moves one resting axis by a few steps; first edge after its last byte."""
    targets = {c: (limits[c][0].minimum + 200, 0) for c in range(CHANNELS)}
    request(link, SetTargets(targets), 'SET_TARGETS')
    time.sleep(0.5)
    commanded: list[int] = []
    for index in range(frames):
        axis = index % AXES
        channel = axis % CHANNELS
        slide, spin = targets[channel]
        delta = 8 if (index // AXES) % 2 == 0 else -8
        targets[channel] = (slide + delta, spin) if axis < CHANNELS else (slide, spin + delta)
        reply = request(link, SetTargets({channel: targets[channel]}), 'SET_TARGETS')
        if isinstance(reply, Nack):
            raise SystemExit(f'SET_TARGETS refused: {reply.error_name}')
        commanded.append(axis)
        time.sleep(0.02)  # the move (8 steps) is over long before the next frame
    time.sleep(0.1)
    records = harness.records()
    steps = step_events(records)
    sent = [t for t, f in uart_frames(records, b'R') if f.type == MsgType.SET_TARGETS]
    sent = sent[-frames:]
    delays = []
    for t_ns, axis in zip(sent, commanded, strict=True):
        edges = steps[axis].t_ns
        later = edges[edges > t_ns]
        if len(later):
            delays.append(later[0] - t_ns)
    if len(delays) < frames:
        print(f'(a) {frames - len(delays)} of {frames} frames were followed by no step')
    delays_ns = np.array(delays)
    axes = np.array(commanded[:len(delays)])
    print('(a) SET_TARGETS last byte -> first STEP edge:', percentiles(delays_ns))
    for name, chosen, group in (('slide', axes < CHANNELS, 0), ('spin', axes >= CHANNELS, 1)):
        # From rest at the acceleration limit the first step is due sqrt(2 / a) after the
        # start: that much of the latency is the profile, the rest the firmware's.
        floor_us = 1e6 * np.sqrt(2 / limits[0][group].max_acceleration)
        print(f'    {name:5}: {percentiles(delays_ns[chosen])}; the profile itself needs '
              f'{floor_us:.0f} us (sqrt(2/a))')


def full_speed(link: SerialLink, harness: Harness, speeds: dict[str, int], title: str,
               window_ms: float, load: bool) -> None:
    """(b) and (c): all 16 axes cruising at `speeds` (steps/s) for about a second."""
    hardware = load_hardware(FIRMWARE_HARDWARE)
    for r in hardware.rods:
        slide = AxisLimits(-WIDE, WIDE, speeds['slide'],
                           r.slide.limits_in_steps().max_acceleration)
        spin = AxisLimits(-WIDE, WIDE, speeds['spin'], r.spin.limits_in_steps().max_acceleration)
        reply = request(link, Configure(r.channel, slide, spin), 'CONFIGURE')
        if isinstance(reply, Nack):
            print(f'(c) {title}: CONFIGURE of channel {r.channel} refused: {reply.error_name}')
            return
    before = harness.records()
    t_start = int(before['t_ns'][-1]) if len(before) else 0
    # Far in alternating directions (so DIR differs between neighbours), one frame for all.
    far = {c: ((1 if c % 2 else -1) * (WIDE - 1000), (-1 if c % 2 else 1) * (WIDE - 1000))
           for c in range(CHANNELS)}
    reply = request(link, SetTargets(far), 'SET_TARGETS')
    if isinstance(reply, Nack):
        print(f'(c) {title}: SET_TARGETS refused: {reply.error_name}')
        return
    for _ in range(12):  # 1.2 s, fed by heartbeats
        time.sleep(0.1)
        request(link, Heartbeat(), 'HEARTBEAT')
    records = harness.records()
    steps = step_events(records)
    t_end = int(records['t_ns'][-1])
    # The cruise: from 0.4 s after the frame (every axis accelerated) to its end.
    t0, t1 = t_start + 400_000_000, t_end
    rates = []
    for axis in range(AXES):
        edges = steps[axis].t_ns
        inside = edges[(edges >= t0) & (edges <= t1)]
        rates.append((len(inside) - 1) / ((inside[-1] - inside[0]) * 1e-9)
                     if len(inside) > 1 else 0.0)
    slides, spins = np.array(rates[:CHANNELS]), np.array(rates[CHANNELS:])
    print(f'(c) {title}: asked slide {speeds["slide"]}, spin {speeds["spin"]} steps/s; '
          f'sustained slide min {slides.min():.0f} / max {slides.max():.0f}, '
          f'spin min {spins.min():.0f} / max {spins.max():.0f} steps/s '
          f'over {(t1 - t0) / 1e6:.0f} ms, all 16 moving')
    if load:
        intervals = high_intervals(records, PROBE_PORT, PROBE_BIT)
        intervals = intervals[(intervals[:, 0] >= t0) & (intervals[:, 1] <= t1)]
        if not len(intervals):
            print('(b) the probe PE3 never went HIGH: no ISR load to report')
            return
        window = int(window_ms * 1e6)
        edges = np.arange(t0, t1 - window + 1, window)
        busy = np.zeros(len(edges))
        for start, end in intervals:  # split every interval over the windows it covers
            first, last = (start - t0) // window, (end - t0) // window
            for w in range(int(first), min(int(last), len(edges) - 1) + 1):
                lo, hi = max(start, edges[w]), min(end, edges[w] + window)
                busy[w] += max(0, hi - lo)
        fraction = busy / window
        lengths = intervals[:, 1] - intervals[:, 0]
        period = np.median(np.diff(intervals[:, 0]))
        print(f'(b) ISR load (PE3 HIGH), {window_ms:g} ms windows, all 16 axes at full speed: '
              f'worst {fraction.max() * 100:.1f} %, mean {fraction.mean() * 100:.1f} %; '
              f'longest ISR {lengths.max() / 1000:.1f} us, median {np.median(lengths) / 1000:.1f}'
              f' us, every {period / 1000:.1f} us ({1e9 / period:.0f} Hz)')
    # Back to rest before the next run.
    request(link, Enable(0), 'ENABLE')
    request(link, Enable(0xFF), 'ENABLE')


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--frames', type=int, default=200, help='frames of (a) (200)')
    parser.add_argument('--window-ms', type=float, default=10.0,
                        help='window of the ISR load (b), ms (10)')
    parser.add_argument('--keep', type=Path, help='keep the pin log in this directory')
    args = parser.parse_args()
    for path in (SIM, ELF):
        if not path.exists():
            print(f'{path} is not built: run `make firmware` (or bash scripts/setup.sh)')
            return 2
    firmware_hw = load_hardware(FIRMWARE_HARDWARE)
    project_hw = load_hardware(PROJECT_HARDWARE)
    limits = {r.channel: (r.slide.limits_in_steps(), r.spin.limits_in_steps())
              for r in firmware_hw.rods}
    directory = args.keep or Path(tempfile.mkdtemp(prefix='firmware_timing.'))
    directory.mkdir(parents=True, exist_ok=True)
    start = [r.slide.zero_offset for r in firmware_hw.rods] + [1000] * CHANNELS
    harness = Harness(directory, start)
    link = SerialLink(str(harness.link), 1_000_000, Hello(1, 0), reply_timeout=1.0)
    link.start()
    try:
        deadline = time.monotonic() + 20
        while link.state != LinkState.UP:
            if time.monotonic() > deadline:
                raise SystemExit(f'no handshake: {link.stats().last_error}')
            time.sleep(0.02)
        set_up(link, limits)
        latency(link, harness, limits, args.frames)
        need = {name: {axis: max(getattr(r, axis).limits_in_steps().max_speed for r in hw.rods)
                       for axis in ('slide', 'spin')}
                for name, hw in (('firmware/config', firmware_hw),
                                 ('config', project_hw))}
        full_speed(link, harness, need['firmware/config'],
                   'firmware/config/hardware.yaml speeds', args.window_ms, load=True)
        top = need['config']['slide']
        full_speed(link, harness, {'slide': top, 'spin': top},
                   f'every axis asked {top} (config/hardware.yaml slides)', args.window_ms,
                   load=False)
        print(f'    needs: config/hardware.yaml slide {need["config"]["slide"]}, spin '
              f'{need["config"]["spin"]} steps/s; firmware/config/hardware.yaml slide '
              f'{need["firmware/config"]["slide"]}, spin {need["firmware/config"]["spin"]}')
        lag = harness.command('time').split()
        print(f'    simulated {int(lag[1]) / 1e9:.1f} s, behind real time by '
              f'{int(lag[2]) / 1e6:.0f} ms in all')
    finally:
        link.close()
        harness.close()
    if args.keep:
        print(f'pin log: {harness.pins}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
