"""The sweep pipeline: stamped pings, navigation and sonar settings in, finished sweeps out.

pPlumeDetector, a replay into it and ``auvplume detect --alog`` all run this one class, so they
give the same sweeps and the same clusters. It

* puts entries back in time order when a log player delivered them in batches
  (:class:`ArrivalOrder`),
* places each beam with the nav interpolated at its own ping time (:class:`NavHistory`),
* holds a finished sweep until the nav after its last beam is in (at most ``nav_wait``),
* never places a cluster across a nav jump (:meth:`NavHistory.jumps_between`): a sweep whose
  beams straddle one at its very start or end (at most :data:`MAX_CUT_BEAMS` beams on the other
  side, or between the nav samples either side of it, where the pose is unknown) is processed
  without them, each beam with its own nav; one straddling it further in is dropped, since a
  cluster cut by the jump would be placed by the part of it left; both are counted and described,
* ignores the first ping and the first sample of each nav field when stamped before
  ``not_before``: that is what a MOOSDB hands a registering client (the last value of each
  variable, maybe minutes old, for a restarted app); everything after it is fresh mail, whatever
  its stamp, so a log replayed with its logged times is processed whole,
* rebuilds the detector when the range, the speed of sound or the origin change,
* and confirms plumes across sweeps (:meth:`SweepPipeline.confirm`, a
  :class:`~auvplume.detection.tracking.PlumeTracker`), once each sweep is processed.

Example: a vehicle heading north at 1 m/s over a 100-gradian sector, pinged every 0.1 s.

>>> from types import SimpleNamespace as Ping
>>> pipeline = SweepPipeline(DetectorConfig(range_m=5.0))
>>> pipeline.set_sonar("START_ANGLE_GRADS", 150); pipeline.set_sonar("STOP_ANGLE_GRADS", 250)
>>> for step, angle in enumerate(range(150, 251)):
...     t = 0.1 * step
...     pipeline.add_nav("y", t, t); pipeline.add_nav("x", 0.0, t); pipeline.add_nav("heading", 0.0, t)
...     pipeline.add_ping(Ping(angle=angle, data=np.zeros(100, np.uint8), sample_period=0), t)
>>> finished = pipeline.poll() + pipeline.flush()
>>> [(f.scan, len(f.sweep.angles), f.time) for f in finished]
[(1, 101, 10.0)]
>>> round(finished[0].sweep.nav_at(200).y, 6)   # the nav at that beam's own ping time
5.0
"""
from __future__ import annotations

import dataclasses
import math
from collections import deque
from dataclasses import dataclass
from typing import Callable, Iterable, Iterator

import numpy as np

from auvplume.detection.detector import Detector, DetectorConfig, Sweep, SweepResult, beam_of
from auvplume.detection.navigation import FIELDS as NAV_HISTORY_FIELDS
from auvplume.detection.navigation import NavHistory
from auvplume.detection.sweep import FULL_TURN
from auvplume.detection.tracking import ConfirmedPlume, PlumeTracker, TrackerConfig
from auvplume.ping360.messages import AUTO_DEVICE_DATA, MalformedPing, decode_ping

NAV_FIELDS = {"NAV_X": "x", "NAV_Y": "y", "NAV_HEADING": "heading"}   # MOOS name -> NavHistory field
NAV_WAIT_SECS = 1.0      # clock seconds a finished sweep waits for the nav after its last beam
PLAYER_TICK_SECS = 0.01  # uPlayback posts one batch per 10 ms of wall time
MAX_HEAD_STEP_GRADS = 50  # longer steps between consecutive pings are a slew, not a scan
BATCH_HOLD_SECS = 0.25   # clock seconds after which a batch nothing followed is taken as complete
SONAR_PREFIX = "SONAR"    # the sonar variables' prefix, pPlumeDetector's and auvplume detect's default
MAX_CUT_BEAMS = 5        # beams a sweep may lose to a nav jump and still be processed
SONAR_SETTINGS = ("START_ANGLE_GRADS", "STOP_ANGLE_GRADS", "NUM_STEPS", "RANGE", "SPEED_OF_SOUND",
                  "TRANSMIT_ENABLE")
PING = "ping"


@dataclass(frozen=True)
class FinishedSweep:
    """A sweep whose beams all carry their nav, ready to be processed (on any thread).

    Attributes
    ----------
    scan : int
        1 for the pipeline's first sweep, 2 for the next... (``PLUME_DETECTOR_NUM_SCANS``).
    sweep : Sweep
    detector : Detector
        The detector that assembled it (the settings it was scanned with).
    time : float
        Time stamp of its last beam.
    """

    scan: int
    sweep: Sweep
    detector: Detector
    time: float

    def process(self) -> SweepResult:
        """Grid, cluster and georeference it (the heavy part; thread-safe)."""
        return self.detector.process(self.sweep)


@dataclass
class _Entry:
    stamp: float
    kind: str      # PING or a NavHistory field
    item: object   # the ping, or the nav value


class ArrivalOrder:
    """Puts entries back in time order and gives each a usable time, whatever played them.

    Live mail keeps its own time stamps. A log player may not: MOOS uPlayback posts one batch
    per 10 ms tick, the tick's entries newest first, each stamped with the moment its line was
    parsed rather than its logged time. An entry whose stamp is not later than its
    predecessor's therefore joins its predecessor's batch. A batch holding two pings, or one nav
    field twice, can only come from such a player (live, one sender's stamps increase): it is
    put in order by stamp, and among equal stamps newest first reversed unless the ping angles
    run more smoothly in arrival order, and its entries are spread evenly over the ``tick``
    before its stamp (consecutive nav fields, posted together, share one place). Any other batch
    keeps its stamps, in stamp order.

    Within a tick only the order survives: nothing a player delivers tells a ping 1 ms after a
    nav from one 90 ms after it, so above warp 1 a beam's time is an estimate (see
    ``test_uplayback_cannot_tell_apart_logs_whose_live_centres_differ``).

    >>> order = ArrivalOrder()
    >>> [(round(t, 4), kind, angle) for t, kind, angle in
    ...  order.add(1.0, "ping", 12) + order.add(1.0, "ping", 11) + order.add(1.0, "ping", 10)
    ...  + order.add(1.01, "ping", 13)]
    [(0.9917, 'ping', 10), (0.995, 'ping', 11), (0.9983, 'ping', 12)]
    """

    def __init__(self, tick: float = PLAYER_TICK_SECS, angle: Callable[[object], int] = lambda item: item):
        self.tick = tick
        self._angle = angle
        self._batch: list[_Entry] = []
        self._last_time = -math.inf
        self._last_angles: list[int] = []  # of the last two pings released
        self.player = False         # the input has shown it comes from a player
        self.reordered_batches = 0  # batches put in order and retimed

    def __len__(self) -> int:
        """Entries queued and not yet released."""
        return len(self._batch)

    def add(self, stamp: float, kind: str, item) -> list[tuple[float, str, object]]:
        """Queue one entry; the entries of the batch it closes, as (time, kind, item) in order."""
        released = self.release() if self._batch and stamp > self._batch[-1].stamp else []
        self._batch.append(_Entry(float(stamp), kind, item))
        return released

    def release(self) -> list[tuple[float, str, object]]:
        """The queued batch, as if it were complete (nothing more will join it)."""
        batch, self._batch = self._batch, []
        if not batch:
            return []
        fields = [e.kind for e in batch if e.kind != PING]
        if len(batch) - len(fields) >= 2 or len(fields) != len(set(fields)):
            self.player = True
        ordered = self._order(batch) if self.player else sorted(batch, key=lambda e: e.stamp)
        if self.player:
            self.reordered_batches += 1
            times = self._spread(ordered)
        else:
            times = [e.stamp for e in ordered]
        self._last_time = max(self._last_time, max(times))
        self._last_angles = (self._last_angles + [self._angle(e.item) for e in ordered if e.kind == PING])[-2:]
        return [(t, e.kind, e.item) for t, e in zip(times, ordered)]

    def _order(self, batch: list[_Entry]) -> list[_Entry]:
        candidates = [sorted(reversed(batch), key=lambda e: e.stamp), sorted(batch, key=lambda e: e.stamp)]
        return min(candidates, key=self._head_motion)  # the first (newest first reversed) on a tie

    def _head_motion(self, entries: list[_Entry]) -> tuple[int, int]:
        """How unlike a scanning head the pings' angles move: (turns and standstills, travel).

        A step longer than :data:`MAX_HEAD_STEP_GRADS` is the head slewing to a new sector (the
        first pings of a run), not scanning: it says nothing about the order either way.
        """
        angles = self._last_angles + [self._angle(e.item) for e in entries if e.kind == PING]
        half = FULL_TURN // 2
        steps = [(b - a + half) % FULL_TURN - half for a, b in zip(angles, angles[1:])]
        steps = [s if abs(s) <= MAX_HEAD_STEP_GRADS else None for s in steps]
        turns = sum(s == 0 or (p > 0) != (s > 0) for p, s in zip(steps, steps[1:])
                    if p and s is not None) + steps.count(0)
        return turns, sum(abs(s) for s in steps if s is not None)

    @staticmethod
    def _slots(ordered: list[_Entry]) -> list[int]:
        """Sizes of the runs that happened at one moment: a ping, or nav fields posted together."""
        slots, fields_in_slot = [], None
        for entry in ordered:
            if entry.kind != PING and fields_in_slot is not None and entry.kind not in fields_in_slot:
                fields_in_slot.add(entry.kind)
            else:
                fields_in_slot = None if entry.kind == PING else {entry.kind}
                slots.append(0)
            slots[-1] += 1
        return slots

    def _spread(self, ordered: list[_Entry]) -> list[float]:
        """Times spread evenly over the tick before the batch's stamp (not before the last time
        released), one place per slot."""
        slots = self._slots(ordered)
        newest = max(e.stamp for e in ordered)
        span = max(0.0, min(self.tick, newest - self._last_time))
        n = len(slots)
        times = []
        for k, size in enumerate(slots):
            times += [newest - span * (n - 0.5 - k) / n] * size
        return times


class SweepPipeline:
    """Stamped pings, nav and sonar settings in; :class:`FinishedSweep` out, in scan order.

    Parameters
    ----------
    config : DetectorConfig, optional
        The detector's parameters; ``range_m`` and ``speed_of_sound`` are replaced by
        :meth:`set_sonar`'s ``RANGE`` and ``SPEED_OF_SOUND`` when given.
    origin : (lat, lon), optional
        Mission origin, for cluster latitudes and longitudes (:meth:`set_origin` changes it).
    clock : callable, optional
        Seconds now on a steady clock (``time.monotonic`` in an app: the waits are for mail in
        transit, which a MOOS time warp does not speed up); without it the newest stamp seen is
        "now", which makes a run over a log deterministic.
    nav_wait : float
        Longest a finished sweep waits for the nav after its last beam, clock seconds.
    player_tick : float
        See :class:`ArrivalOrder`.
    confirmation : TrackerConfig, optional
        How :meth:`confirm` associates and confirms plumes across sweeps.
    not_before : float
        The first ping and the first sample of each nav field stamped earlier are ignored
        (counted in :attr:`stale_entries`): an app gives its start time.

    Feed it with :meth:`add_ping`, :meth:`add_nav`, :meth:`set_sonar` and :meth:`set_origin`;
    take finished sweeps from :meth:`poll` (call it after feeding and from time to time) and, at
    the end of the input, :meth:`flush`. Pings count only while :attr:`active` (the sector is
    known and the sonar transmits); the caller checks, as pPlumeDetector listens only while ACTIVE.
    """

    def __init__(self, config: DetectorConfig | None = None, origin: tuple[float, float] | None = None, *,
                 clock: Callable[[], float] | None = None, nav_wait: float = NAV_WAIT_SECS,
                 player_tick: float = PLAYER_TICK_SECS, confirmation: TrackerConfig | None = None,
                 not_before: float = -math.inf):
        self.config = config if config is not None else DetectorConfig()
        self.origin = origin
        self._lat, self._lon = origin if origin is not None else (None, None)
        self.nav = NavHistory()
        self.order = ArrivalOrder(player_tick, angle=lambda ping: ping.angle)
        self.nav_wait = nav_wait
        self._clock = clock
        self._newest_stamp = -math.inf
        self._last_arrival = -math.inf  # clock time of the latest entry
        # Sonar settings as last received (None: not yet).
        self.start_grads: int | None = None
        self.stop_grads: int | None = None
        self.num_steps = 1
        self.range_m: float | None = None
        self.speed_of_sound = self.config.speed_of_sound
        self.transmitting = False
        self.detector: Detector | None = None
        self._detector_key: tuple | None = None
        self._waiting: deque[tuple[Sweep, Detector, float]] = deque()  # (sweep, its detector, finished at)
        self.num_scans = 0
        self.tracker = PlumeTracker(confirmation)
        self.dropped_pings = 0  # pings refused when placed (after add_ping accepted them)
        self.last_drop = ""
        self.not_before = not_before
        self.stale_entries = 0    # handed-over pings and nav stamped before not_before
        self._kinds_seen: set[str] = set()   # entry kinds past their first (the DB's handover)
        self.cut_sweeps = 0       # sweeps that straddled a nav jump: cut to one side of it, or dropped
        self.dropped_sweeps = 0   # ... of them dropped
        self.last_cut = ""

    # -- settings (applied at once) ------------------------------------------------------------

    @property
    def configured(self) -> bool:
        """Both sector limits are known."""
        return self.start_grads is not None and self.stop_grads is not None

    @property
    def active(self) -> bool:
        """The sector is known and the sonar transmits: pings are expected and used."""
        return self.configured and self.transmitting

    def set_sonar(self, setting: str, value: float) -> None:
        """One sonar variable by its name without the prefix (one of :data:`SONAR_SETTINGS`)."""
        value = float(value)
        if setting == "START_ANGLE_GRADS":
            self.set_sector(start=int(round(value)))
        elif setting == "STOP_ANGLE_GRADS":
            self.set_sector(stop=int(round(value)))
        elif setting == "NUM_STEPS":
            self.set_sector(steps=max(1, int(round(value))))
        elif setting == "RANGE":
            self.range_m = value
        elif setting == "SPEED_OF_SOUND":
            self.speed_of_sound = value
        elif setting == "TRANSMIT_ENABLE":
            self.transmitting = value >= 0.5
        else:
            raise KeyError(f"not a sonar setting: {setting!r}")

    def set_sector(self, start: int | None = None, stop: int | None = None, steps: int | None = None) -> None:
        """Change the sector limits (device gradians) and/or the step; the partial sweep is dropped."""
        if start is not None:
            self.start_grads = start % FULL_TURN
        if stop is not None:
            self.stop_grads = stop % FULL_TURN
        if steps is not None:
            self.num_steps = steps
        if self.detector is not None and self.configured:
            self.detector.set_sector(self.start_grads, self.stop_grads, self.num_steps)

    def set_origin(self, lat: float | None = None, lon: float | None = None) -> None:
        """The mission origin's latitude and/or longitude (degrees)."""
        if lat is not None:
            self._lat = float(lat)
        if lon is not None:
            self._lon = float(lon)
        if self._lat is not None and self._lon is not None:
            self.origin = (self._lat, self._lon)

    def hold_still(self, x: float, y: float, heading: float) -> None:
        """A vehicle that does not move (a bench or pool log): this pose for every beam."""
        for field, value in zip(NAV_HISTORY_FIELDS, (x, y, heading)):
            self.nav.update(field, float(value), math.inf)

    # -- input (through ArrivalOrder) ----------------------------------------------------------

    def add_ping(self, ping, stamp: float) -> None:
        """One decoded ping with its time stamp; ValueError (the ping is dropped) when it is bad.

        A 2301 ``auto_device_data`` ping's own sector replaces the settings.
        """
        beam_of(ping)
        self._queue(stamp, PING, ping)

    def add_nav(self, field: str, value: float, stamp: float) -> None:
        """One nav sample: ``field`` is x, y or heading (:data:`NAV_FIELDS` maps the MOOS names)."""
        if field not in NAV_HISTORY_FIELDS:
            raise KeyError(f"not a nav field: {field!r}")
        self._queue(stamp, field, float(value))

    def _now(self) -> float:
        return self._clock() if self._clock is not None else self._newest_stamp

    def _queue(self, stamp: float, kind: str, item) -> None:
        first = kind not in self._kinds_seen
        self._kinds_seen.add(kind)
        if first and stamp < self.not_before:
            self.stale_entries += 1
            return
        self._newest_stamp = max(self._newest_stamp, stamp)
        self._last_arrival = self._now()
        self._apply(self.order.add(stamp, kind, item))

    def _apply(self, entries: Iterable[tuple[float, str, object]]) -> None:
        for time, kind, item in entries:
            if kind != PING:
                self.nav.update(kind, item, time)
                continue
            if getattr(item, "message_id", None) == AUTO_DEVICE_DATA and item.num_steps:
                sector = (item.start_angle % FULL_TURN, item.stop_angle % FULL_TURN, max(1, item.num_steps))
                if sector != (self.start_grads, self.stop_grads, self.num_steps):
                    self.set_sector(*sector)
            detector = self._current_detector()
            try:
                sweep = detector.add_ping(item, self.nav.at(time), time)
            except ValueError as exc:  # a range the settings make impossible: skipped, counted
                self.dropped_pings += 1
                self.last_drop = f"ping at angle {item.angle}: {exc}"
                continue
            if sweep is not None:
                self._waiting.append((sweep, detector, self._now()))

    def _current_detector(self) -> Detector:
        """The detector for the current settings; rebuilt (dropping a partial sweep) when they change."""
        key = (self.range_m, self.speed_of_sound, self.origin)
        if self.detector is None or key != self._detector_key:
            config = dataclasses.replace(self.config, speed_of_sound=self.speed_of_sound)
            if self.range_m is not None:
                config = dataclasses.replace(config, range_m=self.range_m)
            self.detector = Detector(config, origin=self.origin)
            self.detector.set_sector(self.start_grads, self.stop_grads, self.num_steps)
            self._detector_key = key
        return self.detector

    # -- output --------------------------------------------------------------------------------

    def poll(self) -> list[FinishedSweep]:
        """The sweeps whose nav is in (or has been waited for long enough), oldest first."""
        now = self._now()
        # A player's tick may reach us in two deliveries: what it queued is held as long as a
        # sweep waits for its nav.
        hold = max(BATCH_HOLD_SECS, self.nav_wait) if self.order.player else BATCH_HOLD_SECS
        if len(self.order) and now - self._last_arrival > hold:
            self._apply(self.order.release())
        return self._release(now, force=False)

    def flush(self, partial: bool = False) -> list[FinishedSweep]:
        """End of input: every finished sweep, and with ``partial`` the one in progress (incomplete)."""
        self._apply(self.order.release())
        finished = self._release(self._now(), force=True)
        if partial and self.detector is not None:
            sweep = self.detector.flush()
            if sweep is not None:
                self._waiting.append((sweep, self.detector, self._now()))
                finished += self._release(self._now(), force=True)
        return finished

    def confirm(self, result: SweepResult) -> list[ConfirmedPlume]:
        """Cross-sweep confirmation: give it every processed sweep's result in scan order (empty
        ones too, they count as sweeps that did not see a plume); every plume confirmed so far."""
        return self.tracker.update(result.clusters)

    def _cut_at_jumps(self, sweep: Sweep, jumps) -> Sweep | None:
        """The sweep without the beams on the short side of the jumps, or None (dropped) when that
        is more than :data:`MAX_CUT_BEAMS`; counted and described (:attr:`last_cut`)."""
        stretches = _stretches({a: float(sweep.times[a]) for a in sweep.angles}, jumps)
        kept = set(max(stretches, key=len, default=[]))
        self.cut_sweeps += 1
        what = (f"a sweep of {len(sweep.angles)} beams straddled a nav jump of "
                f"{max(j[2] for j in jumps):.1f} m at {jumps[0][1]:.2f} s")
        if len(sweep.angles) - len(kept) > MAX_CUT_BEAMS:
            self.dropped_sweeps += 1
            self.last_cut = f"{what}: dropped ({len(sweep.angles) - len(kept)} beams on the other side)"
            return None
        for angle in set(sweep.angles) - kept:
            sweep.present[angle] = False
            sweep.segmented[angle] = 0
            sweep.intensities[angle] = 0
        self.last_cut = f"{what}: processed without the {len(sweep.angles) - len(kept)} beams on the other side"
        return dataclasses.replace(sweep, angles=tuple(a for a in sweep.angles if a in kept), complete=False)

    def _release(self, now: float, force: bool) -> list[FinishedSweep]:
        out = []
        while self._waiting:
            sweep, detector, finished_at = self._waiting[0]
            last_beam = float(np.nanmax(sweep.times[list(sweep.angles)]))
            if not force and self.nav.newest_time() < last_beam and now - finished_at < self.nav_wait:
                break
            self._waiting.popleft()
            first_beam = float(np.nanmin(sweep.times[list(sweep.angles)]))
            jumps = self.nav.jumps_between(first_beam, last_beam)
            if jumps:
                sweep = self._cut_at_jumps(sweep, jumps)
                if sweep is None:
                    continue
            for angle in sweep.angles:
                pose = self.nav.at(sweep.times[angle])
                sweep.nav[angle] = (pose.x, pose.y, pose.heading)
            self.num_scans += 1
            out.append(FinishedSweep(self.num_scans, sweep, detector, last_beam))
        return out


def _stretches(times: dict, jumps) -> list[list[int]]:
    """The beams (angle -> time) between consecutive jumps, in time order; a beam strictly
    inside a jump's interval (its pose unknown) is in none."""
    stretches: dict[int, list[int]] = {}
    for angle, t in sorted(times.items(), key=lambda item: item[1]):
        if any(t0 < t < t1 for t0, t1, _ in jumps):
            continue
        stretches.setdefault(sum(t >= t1 for _, t1, _ in jumps), []).append(angle)
    return list(stretches.values())


def run_log(pipeline: SweepPipeline, entries: Iterable, sonar_prefix: str = SONAR_PREFIX + "_",
            on_bad_entry: Callable[[object, Exception], None] | None = None) -> Iterator[FinishedSweep]:
    """Feed a mission log's entries to ``pipeline`` as pPlumeDetector's mail would; its sweeps.

    ``entries`` have ``name``, ``value`` and ``time`` (:class:`auvplume.moos.alog.LogEntry`), in
    the order they were delivered. Pings count while the pipeline is :attr:`~SweepPipeline.active`;
    an entry that cannot be read (a malformed ping, a value that is no number) goes to
    ``on_bad_entry(entry, error)`` and is skipped.
    """
    ping_name = sonar_prefix + "PING_DATA"
    settings = {sonar_prefix + name: name for name in SONAR_SETTINGS}
    for entry in entries:
        name = entry.name
        try:
            if name in NAV_FIELDS:
                pipeline.add_nav(NAV_FIELDS[name], float(entry.value), entry.time)
            elif name == ping_name:
                if pipeline.active and isinstance(entry.value, (bytes, bytearray)):
                    pipeline.add_ping(decode_ping(bytes(entry.value)), entry.time)
            elif name in settings:
                pipeline.set_sonar(settings[name], float(entry.value))
            elif name == "LAT_ORIGIN":
                pipeline.set_origin(lat=float(entry.value))
            elif name == "LONG_ORIGIN":
                pipeline.set_origin(lon=float(entry.value))
        except (MalformedPing, ValueError, TypeError) as exc:
            if on_bad_entry is not None:
                on_bad_entry(entry, exc)
        yield from pipeline.poll()
    yield from pipeline.flush()


def live_offset(posted: Iterable[float], ended: Iterable[float]) -> int:
    """How many of the pipeline's sweeps over a whole mission log came before the live detector's
    first: live sweep k is the pipeline's sweep k + offset.

    A log holds the pings from the sonar's first, but pPlumeDetector hears them only once it has
    started and registered, under load a sweep or two later. ``posted`` are the log times of its
    ``PLUME_DETECTOR_NUM_SCANS`` posts, ``ended`` the last-beam times of the pipeline's sweeps (in
    scan order). A post comes once its sweep's last beam is in, so it counts every sweep up to its
    own; one that lags further only counts more: the offset is the smallest any post shows. The
    live detector's first sweep may be partial: compare from its second.

    >>> live_offset(posted=[26.0, 30.5, 36.2], ended=[21.5, 25.9, 30.4, 35.0, 39.6])
    1
    """
    ended = sorted(ended)
    offsets = [sum(1 for t in ended if t <= post) - k for k, post in enumerate(posted, start=1)]
    if not offsets:
        raise ValueError("the log holds no PLUME_DETECTOR_NUM_SCANS post")
    if min(offsets) < 0:
        raise ValueError("a live sweep was posted before the pipeline's same sweep ended: not the same log")
    return min(offsets)
