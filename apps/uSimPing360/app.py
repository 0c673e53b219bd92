"""uSimPing360: a simulated Ping360 on UDP, seeing a seep's bubble plume from the vehicle's pose.

The device emulator is auvplume.ping360.sim; this shell builds its scene from the ProcessConfig
block, feeds it the vehicle's NAV_X/NAV_Y/NAV_HEADING/NAV_DEPTH from the MOOSDB, and runs it at
the mission's time warp so that pings arrive as fast as a real sonar's would in MOOS time. A
fish school (``fish_school_count`` > 0) swims through the scene at a constant velocity: clutter
the detector must not confirm as a plume.
"""
from __future__ import annotations

from functools import partial

from auvplume.formats import PointSpecError, parse_optional_points
from auvplume.moos.app import ConfigError, MOOSApp, Param, Var, on_number, run_app
from auvplume.moos.interface import params_from
from auvplume.ping360.link import LinkConfig
from auvplume.ping360.scene import FishSchool, Plume, Scene
from auvplume.ping360.sim import LivePose, Ping360Simulator
from auvplume.sim.sea import SeaConfig

NAV = LivePose.VARIABLES


class USimPing360(MOOSApp):
    NAME = "uSimPing360"
    SUMMARY = "Simulated Ping360 on UDP looking at a seep's bubble plume"
    PARAMETERS = [
        # where iPing360Device looks for the sonar by default, and the seep the fluorometers see
        *params_from(LinkConfig, {"udp_port": "udp_port"}),
        *params_from(SeaConfig, {"seep_x": "seep_x", "seep_y": "seep_y"}),
        Param("extra_seeps", "string", "", "More seeps like the first, 'x,y : x,y' in local metres (a field of several; none by default)"),
        *params_from(Plume, {"plume_radius": "radius", "plume_density": "density",
                             "plume_top_depth": "top_depth"}),
        *params_from(Scene, {"water_depth": "water_depth"}),
        Param("firmware", "string", "3.1.1", "Firmware version the device reports (that of the recorded "
              "Ping360s: one transducer message per ping; newer than 3.3.0: auto-transmit)"),
        Param("seed", "int", 1, "Random seed of the scene's speckle and noise"),
        Param("fish_school_count", "int", 0, "Fish in a school swimming through the scene (0: no school)",
              lo=0, hi=10000),
        Param("fish_school_x", "double", 22.0, "The school's centre at simulated time 0, local metres east"),
        Param("fish_school_y", "double", -95.0, "The school's centre at simulated time 0, local metres north"),
        Param("fish_school_vx", "double", 0.0, "The school's velocity east, m/s"),
        Param("fish_school_vy", "double", 1.0, "The school's velocity north, m/s"),
        Param("fish_school_radius", "double", 2.0, "Radius of the disc the fish keep to, m", lo=0.1),
        Param("fish_school_depth", "double", 30.0, "Depth of the school, m", lo=0),
    ]
    SUBSCRIBES = [Var(name, "double", "Vehicle pose for the sonar's view") for name in NAV]
    PUBLISHES = [Var("USIMPING360_STATUS_STRING", "string", "Where the simulated device listens")]

    def on_startup(self, config, mission):
        density = self.param("plume_density")
        try:
            extra = parse_optional_points(self.param("extra_seeps"))
        except PointSpecError as exc:
            raise ConfigError(f"extra_seeps in ProcessConfig = {config.name} of {config.source}: {exc}") from None
        plumes = []
        if density > 0:
            for x, y in [(self.param("seep_x"), self.param("seep_y")), *extra]:
                plumes.append(Plume(x=x, y=y, radius=self.param("plume_radius"), density=density,
                                    top_depth=self.param("plume_top_depth")))
        schools = []
        if self.param("fish_school_count"):
            schools.append(FishSchool(self.param("fish_school_x"), self.param("fish_school_y"),
                                      depth=self.param("fish_school_depth"), radius=self.param("fish_school_radius"),
                                      count=self.param("fish_school_count"), vx=self.param("fish_school_vx"),
                                      vy=self.param("fish_school_vy"), seed=self.param("seed")))
        scene = Scene(plumes=plumes, schools=schools, water_depth=self.param("water_depth"),
                      seed=self.param("seed"))
        self.pose = LivePose()
        self.simulator = Ping360Simulator(scene, udp_port=self.param("udp_port"), firmware=self.param("firmware"),
                                          speedup=mission.time_warp, pose_source=self.pose)
        self.simulator.start()

    def mail_table(self):
        return {name: on_number(partial(self.pose.update, name)) for name in NAV}

    def on_connect(self):
        host, port = self.simulator.udp_address
        self.notify("USIMPING360_STATUS_STRING", f"listening on udp {host}:{port}")

    def on_quit(self):
        self.simulator.stop()

    def build_report(self):
        pose = self.pose.pose_at(0.0)
        host, port = self.simulator.udp_address
        return (f"Simulated Ping360 on udp {host}:{port}, {len(self.simulator.scene.plumes)} plume(s), "
                f"{len(self.simulator.scene.schools)} fish school(s)\n"
                f"Pose: x={pose.x:.1f} y={pose.y:.1f} heading={pose.heading:.0f} depth={pose.depth:.1f}")


def main(argv=None) -> int:
    return run_app(USimPing360, argv)


if __name__ == "__main__":
    raise SystemExit(main())
