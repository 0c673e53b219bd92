"""uSimUviLux: the PAH and CDOM UviLux fluorometers, sampling a simulated seep plume.

Publishes what the vehicle's UviLux interface gives the MOOSDB (thesis Appendix C.5.1) at
``sample_rate`` Hz of MOOS time, from the vehicle's NAV_X, NAV_Y and NAV_DEPTH. The sea is
``auvplume.sim.sea``'s time-varying puff plume seen through lagging sensors (``plume = puffs``,
the default) or the steady plume of ``auvplume.sim.fluorometer`` (``plume = steady``, the
estimator's own forward model, for comparison). Parameters and bounds are the library's.
"""
from __future__ import annotations

from dataclasses import replace

from auvplume.apps.conventions import CURRENT_VARS
from auvplume.formats import PointSpecError, parse_optional_points
from auvplume.moos.app import ConfigError, MOOSApp, Param, Var, nav_into, run_app
from auvplume.moos.interface import params_from
from auvplume.sim.fluorometer import PlumeField, UviLuxSimulator
from auvplume.sim.sea import CurrentMeter, LaggedFluorometer, PuffPlume, SeaConfig

SHARED_PARAMS = {  # ProcessConfig key -> field of both SeaConfig and PlumeField
    "seep_x": "seep_x", "seep_y": "seep_y", "current_towards": "current_towards_deg",
    "background": "background_qsu", "layer_depth": "layer_depth_m", "layer_thickness": "layer_thickness_m",
    "cdom_fraction": "cdom_fraction", "cdom_background": "cdom_background_qsu",
}
SEA_PARAMS = {  # ProcessConfig key -> SeaConfig field (plume = puffs)
    "peak": "source_qsu", "current_speed": "current_speed", "current_turn": "current_turn_deg_per_h",
    "meander_speed": "meander_speed", "meander_time": "meander_time_s", "burst_on": "burst_on_s",
    "burst_off": "burst_off_s", "puff_radius": "puff_radius_m", "puff_growth": "puff_growth_m3_s",
    "puff_diffusivity": "puff_diffusivity_m2_s", "decay_time": "decay_s", "heave": "heave_m",
    "heave_time": "heave_time_s", "gradient": "gradient_qsu_per_100m", "gradient_towards": "gradient_towards_deg",
    "time_step": "step_s",
}
STEADY_PARAMS = {  # ProcessConfig key -> PlumeField field (plume = steady)
    "decay_length": "decay_length_m", "upstream_length": "upstream_length_m", "source_width": "source_width_m",
    "spread_per_m": "spread_per_m",
}
SENSOR_PARAMS = {"response_time": "response_s", "noise": "noise_qsu", "error_rate": "error_rate"}
METER_PARAMS = {"current_noise": "noise_m_s", "current_bias": "bias_m_s", "compass_error": "heading_error_deg"}


class USimUviLux(MOOSApp):
    NAME = "uSimUviLux"
    SUMMARY = "Simulated UviLux PAH/CDOM fluorometers in a seep plume"
    PARAMETERS = [
        Param("plume", "string", "puffs", "the sea: puffs (time-varying, sim/sea.py) or steady "
              "(the estimator's forward model, sim/fluorometer.py)", choices=("puffs", "steady")),
        *params_from(SeaConfig, SHARED_PARAMS),
        *params_from(SeaConfig, SEA_PARAMS),
        *params_from(PlumeField, STEADY_PARAMS),
        *params_from(LaggedFluorometer, SENSOR_PARAMS),
        Param("publish_current", "bool", True, "plume = puffs: publish the vehicle's estimate of the sea's "
              "current with each reading (as a DVL-equipped AUV makes it)"),
        *params_from(CurrentMeter, METER_PARAMS),
        Param("extra_seeps", "string", "", "More seeps like the first, 'x,y : x,y' in local metres (a field of several; none by default); their PAH adds up (plume = puffs)"),
        Param("sample_rate", "double", 1.0, "Readings per second of MOOS time", lo=0.01),
        Param("seed", "int", 0, "Random seed", lo=0),
    ]
    SUBSCRIBES = [Var("NAV_X", "double", "m"), Var("NAV_Y", "double", "m"), Var("NAV_DEPTH", "double", "m")]
    PUBLISHES = [
        Var("UVILUX_PAH_FLUORESCENCE", "double", "QSU"),
        Var("UVILUX_CDOM_FLUORESCENCE", "double", "QSU"),
        Var("UVILUX_PAH_QUALITY_FLAG", "double", "Bit-packed quality flags (0 = good)"),
        Var("UVILUX_CDOM_QUALITY_FLAG", "double", "Bit-packed quality flags (0 = good)"),
        *CURRENT_VARS,  # plume = puffs and publish_current: the sea's flow where the vehicle is, noisy
    ]

    def on_startup(self, config, mission):
        seed = self.param("seed")
        shared = {attr: self.param(key) for key, attr in SHARED_PARAMS.items()}
        self.kind = self.param("plume")
        try:
            extra = parse_optional_points(self.param("extra_seeps"))
        except PointSpecError as exc:
            raise ConfigError(f"extra_seeps in ProcessConfig = {config.name} of {config.source}: {exc}") from None
        if extra and self.kind != "puffs":
            raise ConfigError(f"extra_seeps needs plume = puffs (ProcessConfig = {config.name} of {config.source})")
        self.more = []
        if self.kind == "puffs":
            self.sea = SeaConfig(**shared, **{attr: self.param(key) for key, attr in SEA_PARAMS.items()})
            self.plume = PuffPlume(self.sea, seed=seed)
            self.more = [PuffPlume(replace(self.sea, seep_x=x, seep_y=y), seed=seed + k)
                         for k, (x, y) in enumerate(extra, start=1)]
            sensor = {attr: self.param(key) for key, attr in SENSOR_PARAMS.items()}
            self.pah = LaggedFluorometer(**sensor, seed=(seed, 1))
            self.cdom = LaggedFluorometer(**sensor, seed=(seed, 2))
            self.meter = CurrentMeter(**{attr: self.param(key) for key, attr in METER_PARAMS.items()},
                                      seed=(seed, 3)) if self.param("publish_current") else None
        else:
            field = PlumeField(**shared, peak_qsu=self.param("peak"),
                               **{attr: self.param(key) for key, attr in STEADY_PARAMS.items()})
            self.sensor = UviLuxSimulator(field, noise_qsu=self.param("noise"), error_rate=self.param("error_rate"),
                                          seed=seed)
        self.period = 1.0 / self.param("sample_rate")
        self.nav = {}
        self.start = None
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
        if self.start is None:
            self.start = now
        pah, cdom, pah_flag, cdom_flag = self._read(max(now - self.start, 0.0))
        self.notify("UVILUX_PAH_FLUORESCENCE", pah)
        self.notify("UVILUX_CDOM_FLUORESCENCE", cdom)
        self.notify("UVILUX_PAH_QUALITY_FLAG", pah_flag)
        self.notify("UVILUX_CDOM_QUALITY_FLAG", cdom_flag)
        if self.kind == "puffs" and self.meter is not None:
            east, north = self.meter.measure(self.plume.flow(self.plume.time))
            for var, value in zip(CURRENT_VARS, (east, north)):
                self.notify(var.name, float(value))
        self.readings += 1

    def _read(self, t: float) -> tuple[float, float, int, int]:
        x, y, depth = self.nav["x"], self.nav["y"], self.nav["depth"]
        if self.kind == "steady":
            r = self.sensor.read(x, y, depth)
            return r.pah_qsu, r.cdom_qsu, r.pah_flag, r.cdom_flag
        self.plume.advance(max(t, self.plume.time))
        excess = float(self.plume.excess(x, y, depth))
        for plume in self.more:   # further seeps: their own puffs in the same sea
            plume.advance(max(t, plume.time))
            excess += float(plume.excess(x, y, depth))
        pah, pah_flag = self.pah.read(float(self.plume.background(x, y)) + excess, self.plume.time)
        cdom, cdom_flag = self.cdom.read(self.sea.cdom_background_qsu + self.sea.cdom_fraction * excess,
                                         self.plume.time)
        return pah, cdom, pah_flag, cdom_flag

    def build_report(self):
        lines = [f"Plume: {self.kind}", f"Readings published: {self.readings}"]
        if self.kind == "puffs":
            lines += [f"Sea time: {self.plume.time:.0f} s, {self.plume.puffs} puffs, layer centre at "
                      f"{float(self.plume.layer_depth(self.plume.time)):.1f} m"]
        return "\n".join(lines)


def main(argv=None) -> int:
    return run_app(USimUviLux, argv)


if __name__ == "__main__":
    raise SystemExit(main())
