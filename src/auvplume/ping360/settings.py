"""Ping360 acquisition settings: range <-> sample period, transmit duration, sector scanning.

The conversions follow Ping Viewer's Ping360 sensor code (ping-viewer 1ed4508,
``src/sensor/ping360.{h,cpp}``), read as a specification:

* range (thesis Eq. 3.2): ``R = 25e-9 * T * c * N / 2`` with T the sample period in 25 ns ticks;
* its inverse truncates (``T = int(2R / (N c 25e-9))``), and while T is below the firmware
  minimum of 80 ticks the number of samples N is lowered one at a time; we also raise N while T
  is above the documented maximum of 40000 ticks, which Ping Viewer never meets (it always asks
  for 1200 samples);
* automatic transmit duration, the rule Ping Viewer credits to the firmware engineer:
  ``tx = round(8000 R / c)`` µs, at least 2.5 sample periods, then clamped to
  ``[5, min(500, 64 * sample period in µs)]``. (Ping Viewer's code compares with 2.5 sample
  periods expressed in the wrong unit, so that step never binds there; at its 1200 samples the
  step cannot bind anyway, because 8000 R / c >= 2.5 T whenever N >= 625.)
"""
from __future__ import annotations

from dataclasses import dataclass

from auvplume.tunable import problems, tunable

from . import messages
from .units import GRADS_PER_TURN, TICK_SECONDS, range_m  # noqa: F401  (re-exported)

MIN_SAMPLE_PERIOD = 80
MAX_SAMPLE_PERIOD = 40000
MAX_NUMBER_OF_SAMPLES = 1200
MIN_TRANSMIT_DURATION = 5
MAX_TRANSMIT_DURATION = 500


class SettingsError(ValueError):
    """A setting out of its range; the message names the setting."""


def sample_period_for(range_m: float, number_of_samples: int, speed_of_sound: float = 1500.0) -> int:
    """Eq. 3.2 solved for the sample period, truncated to whole ticks as Ping Viewer does."""
    return int(2.0 * range_m / (number_of_samples * speed_of_sound * TICK_SECONDS))


def samples_and_period(range_m: float, number_of_samples: int,
                       speed_of_sound: float = 1500.0) -> tuple[int, int]:
    """(number_of_samples, sample_period) the device can use for a range.

    Keeps the requested number of samples when the sample period fits in 80..40000 ticks,
    otherwise moves it the least that makes it fit.
    """
    n = number_of_samples
    period = sample_period_for(range_m, n, speed_of_sound)
    while period < MIN_SAMPLE_PERIOD and n > 1:
        n -= 1
        period = sample_period_for(range_m, n, speed_of_sound)
    while period > MAX_SAMPLE_PERIOD and n < MAX_NUMBER_OF_SAMPLES:
        n += 1
        period = sample_period_for(range_m, n, speed_of_sound)
    if not MIN_SAMPLE_PERIOD <= period <= MAX_SAMPLE_PERIOD:
        raise SettingsError(f"range {range_m} m cannot be sampled with 1..{MAX_NUMBER_OF_SAMPLES}"
                            f" samples at {speed_of_sound} m/s")
    return n, period


def max_transmit_duration(sample_period: int) -> int:
    """Firmware limit: min(500 µs, 64 sample periods in µs)."""
    return min(MAX_TRANSMIT_DURATION, int(sample_period * TICK_SECONDS * 64e6))


def transmit_duration_for(sample_period: int, number_of_samples: int,
                          speed_of_sound: float = 1500.0) -> int:
    """Ping Viewer's automatic transmit duration in µs for these settings."""
    duration = round(8000.0 * range_m(sample_period, number_of_samples, speed_of_sound)
                     / speed_of_sound)
    duration = max(int(2.5 * sample_period * TICK_SECONDS * 1e6), duration)
    return max(MIN_TRANSMIT_DURATION, min(max_transmit_duration(sample_period), duration))


# --------------------------------------------------------------------------------------------
# Sectors


def sector_angles(start: int, stop: int, num_steps: int = 1) -> list[int]:
    """One pass over the clockwise arc start -> stop, both inclusive, every ``num_steps`` grads.

    The arc crosses 0 when start > stop; the stop angle ends the pass even when it is not a whole
    number of steps from the start. start == stop, or an arc of 399 grads (0 -> 399, as Ping
    Viewer sends for a full turn), means the whole turn (400 grads).
    """
    span = (stop - start) % GRADS_PER_TURN
    if span in (0, GRADS_PER_TURN - 1):
        return [(start + k) % GRADS_PER_TURN for k in range(0, GRADS_PER_TURN, num_steps)]
    angles = [(start + k) % GRADS_PER_TURN for k in range(0, span + 1, num_steps)]
    if angles[-1] != stop % GRADS_PER_TURN:
        angles.append(stop % GRADS_PER_TURN)
    return angles


class SectorScan:
    """Endless transmit angles for a sector: start -> stop, back to start, and so on.

    The edges are not repeated (…49, 50, 49…), as the real sector logs show. A full turn
    (start == stop, or 0 -> 399) keeps turning clockwise through 399 -> 0.
    """

    def __init__(self, start: int, stop: int, num_steps: int = 1) -> None:
        self.start, self.stop, self.num_steps = start, stop, num_steps
        self.full_turn = (stop - start) % GRADS_PER_TURN in (0, GRADS_PER_TURN - 1)
        self._pass = sector_angles(start, stop, num_steps)
        self._index = 0
        self._forward = True

    def __iter__(self) -> SectorScan:
        return self

    def __next__(self) -> int:
        angle = self._pass[self._index]
        if self.full_turn or len(self._pass) == 1:
            self._index = (self._index + 1) % len(self._pass)
            return angle
        if self._forward and self._index == len(self._pass) - 1:
            self._forward = False
        elif not self._forward and self._index == 0:
            self._forward = True
        self._index += 1 if self._forward else -1
        return angle

    def restart_near(self, angle: int) -> None:
        """Continue from the sector angle nearest ``angle`` (after a settings change mid-scan)."""
        distances = [min((a - angle) % GRADS_PER_TURN, (angle - a) % GRADS_PER_TURN)
                     for a in self._pass]
        self._index = distances.index(min(distances))


def in_sector(angle: int, start: int, stop: int) -> bool:
    """Is ``angle`` on the clockwise arc start -> stop (inclusive)?"""
    span = (stop - start) % GRADS_PER_TURN
    return span == 0 or (angle - start) % GRADS_PER_TURN <= span


# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SonarSettings:
    """What the operator asks for (thesis C.5.3: its defaults and ranges, iPing360Device's
    inputs); the device values are derived."""
    gain: int = tunable(1, "analog gain: 0 low, 1 normal, 2 high", lo=0, hi=2)
    range_m: float = tunable(15.0, "metres; sets the sample period (and, at short ranges, fewer"
                             " samples) and the transmit duration as Ping Viewer does", lo=0.1, hi=50)
    speed_of_sound: float = tunable(1500.0, "m/s, for the range calculation (1500 in salt water,"
                                    " 1450 in fresh)", lo=1450, hi=1550)
    transmit_frequency: int = tunable(750, "kHz (650-850 is practical)", lo=500, hi=1000)
    number_of_samples: int = tunable(600, "samples per ping requested; see effective_samples",
                                     lo=1, hi=MAX_NUMBER_OF_SAMPLES)
    start_angle: int = tunable(350, "sector start, grads, inclusive; the sector runs clockwise"
                               " from start to stop", lo=0, hi=GRADS_PER_TURN - 1)
    stop_angle: int = tunable(50, "sector stop, grads, inclusive", lo=0, hi=GRADS_PER_TURN - 1)
    num_steps: int = tunable(1, "grads (0.9 degree motor steps) between pings", lo=1, hi=10)
    mode: int = 1
    delay: int = tunable(0, "extra ms between auto-transmit pings", lo=0, hi=100)

    def __post_init__(self) -> None:
        for name, problem in problems(self)[:1]:
            raise SettingsError(f"{name} {getattr(self, name)} {problem}")
        samples_and_period(self.range_m, self.number_of_samples, self.speed_of_sound)

    @property
    def effective_samples(self) -> int:
        """number_of_samples as sent: lowered at short ranges to keep the period >= 80 ticks."""
        return samples_and_period(self.range_m, self.number_of_samples, self.speed_of_sound)[0]

    @property
    def sample_period(self) -> int:
        return samples_and_period(self.range_m, self.number_of_samples, self.speed_of_sound)[1]

    @property
    def transmit_duration(self) -> int:
        return transmit_duration_for(self.sample_period, self.effective_samples, self.speed_of_sound)

    @property
    def actual_range_m(self) -> float:
        """The range the quantised sample period really gives (a little under range_m)."""
        return range_m(self.sample_period, self.effective_samples, self.speed_of_sound)

    def sector(self) -> SectorScan:
        return SectorScan(self.start_angle, self.stop_angle, self.num_steps)

    def transducer(self, angle: int, transmit: bool = True) -> bytes:
        """The 2601 frame that pings once at ``angle`` with these settings."""
        return messages.encode_transducer(
            mode=self.mode, gain_setting=self.gain, angle=angle % GRADS_PER_TURN,
            transmit_duration=self.transmit_duration, sample_period=self.sample_period,
            transmit_frequency=self.transmit_frequency, number_of_samples=self.effective_samples,
            transmit=transmit)

    def auto_transmit(self) -> bytes:
        """The 2602 frame that makes the firmware scan this sector by itself."""
        return messages.encode_auto_transmit(
            mode=self.mode, gain_setting=self.gain, transmit_duration=self.transmit_duration,
            sample_period=self.sample_period, transmit_frequency=self.transmit_frequency,
            number_of_samples=self.effective_samples, start_angle=self.start_angle,
            stop_angle=self.stop_angle, num_steps=self.num_steps, delay=self.delay)
