"""uSimUviLux: the PAH and CDOM UviLux fluorometers, sampling a simulated seep plume.

Publishes what the vehicle's UviLux interface gives the MOOSDB (thesis Appendix C.5.1) at
``sample_rate`` Hz of MOOS time, from the vehicle's NAV_X, NAV_Y and NAV_DEPTH.
"""
from __future__ import annotations

from auvplume.moos.app import MOOSApp, Param, Var, nav_into, run_app
from auvplume.sim.fluorometer import PlumeField, UviLuxSimulator

FIELD_PARAMS = {  # ProcessConfig key -> PlumeField attribute
    "seep_x": "seep_x", "seep_y": "seep_y", "current_towards": "current_towards_deg",
    "peak": "peak_qsu", "background": "background_qsu", "decay_length": "decay_length_m",
    "upstream_length": "upstream_length_m", "source_width": "source_width_m",
    "spread_per_m": "spread_per_m", "layer_depth": "layer_depth_m",
    "layer_thickness": "layer_thickness_m", "cdom_fraction": "cdom_fraction",
    "cdom_background": "cdom_background_qsu",
}


class USimUviLux(MOOSApp):
    NAME = "uSimUviLux"
    SUMMARY = "Simulated UviLux PAH/CDOM fluorometers in a seep plume"
    PARAMETERS = [
        Param(key, "double", getattr(PlumeField(), attr), f"PlumeField.{attr}")
        for key, attr in FIELD_PARAMS.items()
    ] + [
        Param("noise", "double", 0.15, "Sensor noise, QSU (1 sigma)", lo=0),
        Param("error_rate", "double", 0.01, "Probability of a sampling-error quality flag", lo=0, hi=1),
        Param("sample_rate", "double", 1.0, "Readings per second of MOOS time", lo=0.01),
        Param("seed", "int", 0, "Random seed"),
    ]
    SUBSCRIBES = [Var("NAV_X", "double", "m"), Var("NAV_Y", "double", "m"), Var("NAV_DEPTH", "double", "m")]
    PUBLISHES = [
        Var("UVILUX_PAH_FLUORESCENCE", "double", "QSU"),
        Var("UVILUX_CDOM_FLUORESCENCE", "double", "QSU"),
        Var("UVILUX_PAH_QUALITY_FLAG", "double", "Bit-packed quality flags (0 = good)"),
        Var("UVILUX_CDOM_QUALITY_FLAG", "double", "Bit-packed quality flags (0 = good)"),
    ]

    def on_startup(self, config, mission):
        field = PlumeField(**{attr: self.param(key) for key, attr in FIELD_PARAMS.items()})
        self.sensor = UviLuxSimulator(field, noise_qsu=self.param("noise"), error_rate=self.param("error_rate"),
                                      seed=self.param("seed"))
        self.period = 1.0 / self.param("sample_rate")
        self.nav = {}
        self.next_sample = None
        self.readings = 0

    def mail_table(self):
        return nav_into(self.nav, ("x", "y", "depth"))

    def iterate(self):
        if len(self.nav) < 3:
            return
        now = self.curr_time
        if self.next_sample is not None and now < self.next_sample:
            return
        self.next_sample = now + self.period
        reading = self.sensor.read(self.nav["x"], self.nav["y"], self.nav["depth"])
        self.notify("UVILUX_PAH_FLUORESCENCE", reading.pah_qsu)
        self.notify("UVILUX_CDOM_FLUORESCENCE", reading.cdom_qsu)
        self.notify("UVILUX_PAH_QUALITY_FLAG", reading.pah_flag)
        self.notify("UVILUX_CDOM_QUALITY_FLAG", reading.cdom_flag)
        self.readings += 1

    def build_report(self):
        return f"Readings published: {self.readings}"


def main(argv=None) -> int:
    return run_app(USimUviLux, argv)


if __name__ == "__main__":
    raise SystemExit(main())
