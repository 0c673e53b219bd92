"""uSimPing360: a simulated Ping360 on UDP, seeing a seep's bubble plume from the vehicle's pose.

The device emulator is auvplume.ping360.sim; this shell builds its scene from the ProcessConfig
block, feeds it the vehicle's NAV_X/NAV_Y/NAV_HEADING/NAV_DEPTH from the MOOSDB, and runs it at
the mission's time warp so that pings arrive as fast as a real sonar's would in MOOS time.
"""
from __future__ import annotations

from auvplume.moos.app import MOOSApp, Param, Var, run_app
from auvplume.ping360.scene import Plume, Scene
from auvplume.ping360.sim import LivePose, Ping360Simulator

NAV = LivePose.VARIABLES


class USimPing360(MOOSApp):
    NAME = "uSimPing360"
    SUMMARY = "Simulated Ping360 on UDP looking at a seep's bubble plume"
    PARAMETERS = [
        Param("udp_port", "int", 12345, "UDP port the simulated sonar listens on (127.0.0.1)"),
        Param("seep_x", "double", 70.0, "Plume position, local metres east"),
        Param("seep_y", "double", 8.0, "Plume position, local metres north"),
        Param("plume_radius", "double", 3.0, "Plume radius, metres"),
        Param("plume_density", "double", 0.8, "Mean echo where the plume fills the beam (0 = no plume)"),
        Param("plume_top_depth", "double", 5.0, "Depth the bubbles rise to, metres"),
        Param("water_depth", "double", 60.0, "Flat seabed depth, metres"),
        Param("firmware", "string", "3.1.1", "Firmware version the device reports (auto-transmit from 3.1)"),
        Param("seed", "int", 1, "Random seed of the scene's speckle and noise"),
    ]
    SUBSCRIBES = [Var(name, "double", "Vehicle pose for the sonar's view") for name in NAV]
    PUBLISHES = [Var("USIMPING360_STATUS_STRING", "string", "Where the simulated device listens")]

    def on_startup(self, config, mission):
        density = config.get_float("plume_density", 0.8, lo=0.0, hi=1.0)
        plumes = []
        if density > 0:
            plumes.append(Plume(x=config.get_float("seep_x", 70.0), y=config.get_float("seep_y", 8.0),
                                radius=config.get_float("plume_radius", 3.0, lo=0.1),
                                density=density,
                                top_depth=config.get_float("plume_top_depth", 5.0, lo=0.0)))
        scene = Scene(plumes=plumes, water_depth=config.get_float("water_depth", 60.0, lo=1.0),
                      seed=config.get_int("seed", 1))
        self.pose = LivePose()
        self.simulator = Ping360Simulator(scene, udp_port=config.get_int("udp_port", 12345, lo=1, hi=65535),
                                          firmware=config.get("firmware") or "3.1.1",
                                          speedup=mission.time_warp, pose_source=self.pose)
        self.simulator.start()

    def on_connect(self):
        super().on_connect()
        host, port = self.simulator.udp_address
        self.notify("USIMPING360_STATUS_STRING", f"listening on udp {host}:{port}")

    def on_mail(self, msg):
        if msg.is_double():
            self.pose.update(msg.key(), msg.double())

    def on_quit(self):
        self.simulator.stop()

    def build_report(self):
        pose = self.pose.pose_at(0.0)
        host, port = self.simulator.udp_address
        return (f"Simulated Ping360 on udp {host}:{port}, {len(self.simulator.scene.plumes)} plume(s)\n"
                f"Pose: x={pose.x:.1f} y={pose.y:.1f} heading={pose.heading:.0f} depth={pose.depth:.1f}")


def main(argv=None) -> int:
    return run_app(USimPing360, argv)


if __name__ == "__main__":
    raise SystemExit(main())
