"""``auvplume ping360 sim``: the simulator's command line, with its pose from a scripted track or,
as uSimPing360 has it from its mail, from a MOOSDB (:class:`MoosPose`)."""
from __future__ import annotations

import argparse
import signal
import sys
import threading

from auvplume.ping360.scene import Pose, Scene, SceneError, Track, default_scene
from auvplume.ping360.scene_file import load_scene, parse_waypoints
from auvplume.ping360.sim import Firmware, LivePose, Ping360Simulator, PoseSource


class MoosPose(LivePose):
    """A LivePose fed from a MOOSDB (``auvplume.moos``, imported here so the rest of the
    simulator needs no MOOS)."""

    def __init__(self, host: str = "localhost", port: int = 9000, name: str = "uPing360Sim",
                 initial: Pose = Pose()):
        from auvplume import moos as pymoos

        super().__init__(initial)
        self.comms = pymoos.comms()
        self.comms.set_on_connect_callback(self._on_connect)
        self.comms.set_on_mail_callback(self._on_mail)
        self.comms.run(host, port, name)

    def _on_connect(self) -> bool:
        for name in self.VARIABLES:
            self.comms.register(name, 0)
        return True

    def _on_mail(self) -> bool:
        for msg in self.comms.fetch():
            if msg.is_double():
                self.update(msg.key(), msg.double())
        return True

    def close(self) -> None:
        self.comms.close(True)




def _pose_arg(text: str) -> Pose:
    parts = text.replace(",", " ").split()
    if len(parts) != 4:
        raise argparse.ArgumentTypeError(f"{text!r}: need X,Y,HEADING,DEPTH")
    try:
        return Pose(*(float(p) for p in parts))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: X,Y,HEADING,DEPTH must be numbers") from None


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"{text} must be > 0")
    return value


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="auvplume ping360 sim",
        description="Emulate a Ping360 over UDP and/or a pseudo-terminal, echoes from a scene "
                    "(see docs/simulator.md).")
    p.add_argument("--udp", type=int, metavar="PORT", help="answer on UDP PORT (0: any free port)")
    p.add_argument("--host", default="127.0.0.1", help="UDP address to bind (default 127.0.0.1)")
    p.add_argument("--pty", nargs="?", const="", metavar="LINK",
                   help="open a pseudo-terminal; with LINK, also make a symlink LINK to it")
    p.add_argument("--scene", metavar="FILE", help="scene file (.json, or INI); default: built in")
    p.add_argument("--seed", type=int, help="random seed (speckle, noise lines)")
    p.add_argument("--speedup", type=_positive, default=1.0, help="divide every device delay by K")
    p.add_argument("--firmware", default=str(Firmware()),
                   help="firmware version reported (default %(default)s; <= 3.3.0: no auto-transmit)")
    p.add_argument("--moos-port", type=int, metavar="P", help="take the pose from a MOOSDB")
    p.add_argument("--moos-host", default="localhost", help="MOOSDB host (default localhost)")
    p.add_argument("--moos-name", default="uPing360Sim", help="client name in the MOOSDB")
    p.add_argument("--pose", type=_pose_arg, metavar="X,Y,HEADING,DEPTH",
                   help="constant vehicle pose (overrides the scene's track)")
    p.add_argument("--waypoints", metavar="'X,Y X,Y ...'", help="scripted track instead of a pose")
    p.add_argument("--speed", type=_positive, default=1.5, help="track speed, m/s (default 1.5)")
    p.add_argument("--duration", type=_positive, metavar="S", help="exit after S wall seconds")
    p.add_argument("--print-scene", action="store_true",
                   help="print the scene as JSON (a starting point for a scene file) and exit")
    return p


def _track_from_args(args, scene: Scene) -> Track:
    base = args.pose or scene.track.pose
    if args.waypoints:
        return Track(pose=base, waypoints=tuple(parse_waypoints(args.waypoints)),
                     speed=args.speed, loop=True)
    if args.pose:
        return Track(pose=args.pose)
    return scene.track


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        scene = load_scene(args.scene, seed=args.seed) if args.scene else default_scene(args.seed)
        track = _track_from_args(args, scene)
        firmware = Firmware.parse(args.firmware)
    except (SceneError, ValueError) as exc:
        print(f"auvplume ping360 sim: {exc}", file=sys.stderr)
        return 2
    if args.print_scene:
        import json

        print(json.dumps(scene.to_dict(), indent=2))
        return 0
    if args.udp is None and args.pty is None:
        print("auvplume ping360 sim: give --udp PORT and/or --pty [LINK]", file=sys.stderr)
        return 2
    pose_source: PoseSource = track
    if args.moos_port is not None:
        try:
            pose_source = MoosPose(args.moos_host, args.moos_port, args.moos_name,
                                   initial=track.pose_at(0.0))
        except (ImportError, AttributeError) as exc:
            print(f"auvplume ping360 sim: no MOOS client available: {exc}", file=sys.stderr)
            return 2
    sim = Ping360Simulator(scene, udp_port=args.udp, host=args.host, pty=args.pty is not None,
                           pty_link=args.pty or None, firmware=firmware, speedup=args.speedup,
                           pose_source=pose_source)
    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    try:
        sim.start()
    except OSError as exc:
        print(f"auvplume ping360 sim: {exc}", file=sys.stderr)
        return 1
    try:
        for line in sim.describe():
            print(f"ping360 sim: firmware {firmware}, {line}", flush=True)
        done.wait(args.duration)
    except KeyboardInterrupt:
        pass
    finally:
        stats = sim.stats()
        sim.stop()
        print("ping360 sim: " + ", ".join(f"{k} {v}" for k, v in stats.items()),
              file=sys.stderr, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
