"""``auvplume ping360 read FILE`` (log summary) and ``auvplume ping360 sim ...`` (the simulator)."""
from __future__ import annotations

import argparse
import json
import sys
from collections import Counter

from . import log as pvlog
from .messages import (DEVICE_INFORMATION, PING_IDS, EmptyPing, MalformedPing, decode_message,
                       decode_ping)
from .settings import GRADS_PER_TURN
from .units import range_m


def covering_arc(angles: set[int]) -> tuple[int, int]:
    """The smallest clockwise arc (start, stop) holding every angle: it starts after the widest gap."""
    ordered = sorted(angles)
    if len(ordered) == 1:
        return ordered[0], ordered[0]
    gaps = [((b - a) % GRADS_PER_TURN, b, a) for a, b in zip(ordered, ordered[1:] + ordered[:1])]
    width, start, stop = max(gaps)
    if width == 1:
        return 0, GRADS_PER_TURN - 1
    return start, stop


def summarise(path: str, speed_of_sound: float = 1500.0) -> dict:
    reader = pvlog.read_log(path)
    ids: Counter[int] = Counter()
    settings: Counter[tuple] = Counter()
    angles: list[int] = []
    empty = malformed = 0
    firmware = None
    first = last = None
    for record in reader:
        ids[record.message_id] += 1
        if record.seconds is not None:
            first = record.seconds if first is None else first
            last = record.seconds
        if record.message_id == DEVICE_INFORMATION and firmware is None:
            try:
                info = decode_message(record.frame)
                firmware = "{firmware_version_major}.{firmware_version_minor}.{firmware_version_patch}".format(**info.fields)
            except MalformedPing:
                pass
        if record.message_id not in PING_IDS:
            continue
        try:
            ping = decode_ping(record.frame)
        except EmptyPing:
            empty += 1
            continue
        except MalformedPing:
            malformed += 1
            continue
        angles.append(ping.angle)
        settings[(ping.message_id, ping.mode, ping.gain_setting, ping.transmit_duration,
                  ping.sample_period, ping.transmit_frequency, ping.number_of_samples)] += 1
    reversals = sum(1 for a, b, c in zip(angles, angles[1:], angles[2:])
                    if ((b - a + 200) % 400 - 200) * ((c - b + 200) % 400 - 200) < 0)
    header = reader.header
    summary = {
        "file": str(path),
        "format": "Ping Viewer log" if header else "plain frame stream",
        "header": None if header is None else {
            "version": header.version, "hash": header.hash, "date_time": header.date_time,
            "tag": header.tag, "os": f"{header.os_name} {header.os_version}".strip(),
            "family": header.family, "device_type": header.device_type,
            "encoding": header.encoding},
        "chunks": reader.chunks,
        "frames": reader.frames,
        "messages": {str(k): v for k, v in sorted(ids.items())},
        "pings": len(angles),
        "empty_pings": empty,
        "malformed_pings": malformed,
        "bad_frames": reader.bad_frames,
        "discarded_bytes": reader.discarded_bytes,
        "truncated_record": reader.truncated_record,
        "firmware": firmware,
        "duration_s": None if first is None else round(last - first, 3),
        "speed_of_sound": speed_of_sound,
        "settings": [
            {"message_id": mid, "mode": mode, "gain": gain, "transmit_duration_us": tx,
             "sample_period_ticks": period, "transmit_frequency_khz": freq,
             "number_of_samples": n,
             "range_m": round(range_m(period, n, speed_of_sound), 3), "pings": count}
            for (mid, mode, gain, tx, period, freq, n), count in settings.most_common()],
    }
    if angles:
        start, stop = covering_arc(set(angles))
        summary["angles"] = {"min": min(angles), "max": max(angles), "distinct": len(set(angles)),
                             "first": angles[0], "last": angles[-1], "sector": [start, stop],
                             "reversals": reversals}
    return summary


def format_summary(s: dict) -> str:
    lines = [f"{s['file']}: {s['format']}"]
    if s["header"]:
        h = s["header"]
        build = " ".join(part for part in (h["hash"], h["tag"], h["date_time"]) if part)
        lines.append(f"  header: version {h['version']}, build {build}, {h['os']},"
                     f" device type {h['device_type']}, strings {h['encoding']}")
    messages = ", ".join(f"{k}: {v}" for k, v in s["messages"].items()) or "none"
    lines.append(f"  chunks {s['chunks']}, frames {s['frames']} (by id: {messages})")
    lines.append(f"  bad frames {s['bad_frames']}, discarded bytes {s['discarded_bytes']}"
                 + (", last record truncated" if s["truncated_record"] else ""))
    if s["firmware"]:
        lines.append(f"  firmware {s['firmware']}")
    if s["duration_s"] is not None:
        lines.append(f"  duration {s['duration_s']:.3f} s")
    lines.append(f"  pings {s['pings']} (empty {s['empty_pings']}, malformed {s['malformed_pings']})")
    if "angles" in s:
        a = s["angles"]
        lines.append(f"  angles {a['min']}..{a['max']} grads, {a['distinct']} distinct, first {a['first']},"
                     f" last {a['last']}, sector {a['sector'][0]}->{a['sector'][1]} clockwise,"
                     f" {a['reversals']} reversals")
    for row in s["settings"]:
        lines.append(f"  {row['pings']} x {row['message_id']}: mode {row['mode']}, gain {row['gain']},"
                     f" tx {row['transmit_duration_us']} us, sample period {row['sample_period_ticks']}"
                     f" ({row['sample_period_ticks'] * 0.025:.3f} us), {row['transmit_frequency_khz']} kHz,"
                     f" {row['number_of_samples']} samples -> range {row['range_m']:.3f} m"
                     f" at {s['speed_of_sound']:g} m/s")
    return "\n".join(lines)


def read_main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="auvplume ping360 read",
                                     description="Summarise a Ping Viewer .bin log or a stream of frames.")
    parser.add_argument("files", nargs="+", metavar="FILE")
    parser.add_argument("--speed-of-sound", type=float, default=1500.0, metavar="C",
                        help="for the range column, m/s (default 1500)")
    parser.add_argument("--json", action="store_true", help="print the summaries as JSON")
    args = parser.parse_args(argv)
    status = 0
    for path in args.files:
        try:
            summary = summarise(path, args.speed_of_sound)
        except (OSError, pvlog.LogFormatError) as exc:
            print(f"auvplume ping360 read: {exc}", file=sys.stderr)
            status = 1
            continue
        print(json.dumps(summary) if args.json else format_summary(summary))
        if not summary["frames"]:
            print(f"auvplume ping360 read: {path}: no Ping-protocol frames found", file=sys.stderr)
            status = 1
    return status


USAGE = """usage: auvplume ping360 <command> [options]

commands:
  read    summarise Ping360 logs (pings, angles, settings, range, duration, bad frames)
  export  write a .bin log's or an .alog's pings as CSV, .npz or netCDF (with the nav from an .alog)
  sim     run the Ping360 simulator over UDP or a pseudo-terminal"""


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(USAGE)
        return 0
    command, rest = argv[0], argv[1:]
    if command == "read":
        return read_main(rest)
    if command == "export":
        from . import export

        return export.main(rest)
    if command == "sim":
        from . import sim_cli as sim

        return int(sim.main(rest) or 0)
    print(f"auvplume ping360: unknown command '{command}'\n\n{USAGE}", file=sys.stderr)
    return 2
