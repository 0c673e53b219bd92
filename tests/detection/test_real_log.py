"""The detector on a real Ping360 recording: Duke RoboSub's pool log with a target at ~2.55 m."""
from __future__ import annotations

import pytest

from auvplume.detection import Detector, DetectorConfig, NavState

DUKE_LOG = "data/ping360/duke_robosub/SampleTylerData.bin"


@pytest.mark.parametrize("block_width_m, min_fill", [(0.25, 30.0), (0.5, 30.0), (0.25, 50.0)])
@pytest.mark.parametrize("method", ["block", "dbscan"])
def test_pool_target_found_in_every_complete_sweep(shared_file, block_width_m, min_fill, method):
    from auvplume.ping360.log import iter_pings

    # A 5 m pool scan: the 2 m thesis noise range would hide the target's near side, and the
    # thesis' 1 m block is wider than the target, so pool-sized values.
    config = DetectorConfig(block_width_m=block_width_m, min_fill_percent=min_fill,
                            noise_range_m=0.5, instrument_offset_x_m=0.0,
                            clustering_method=method)
    detector = Detector(config)
    detector.set_sector(150, 250)
    results = [r for ping in iter_pings(shared_file(DUKE_LOG))
               if (r := detector.feed(ping, NavState(0.0, 0.0, 0.0))) is not None]
    complete = [r for r in results if r.complete]
    assert len(complete) >= 4  # the log holds about five passes; the first starts mid-sector
    for result in complete:
        assert result.range_m == pytest.approx(4.995)
        at_target = [c for c in result.clusters
                     if 2.4 <= c.sonar_range_m <= 2.75 and 192 <= c.device_angle <= 199]
        assert at_target, f"sweep {result.scan_index}: {result.clusters}"
        biggest = result.clusters[0]
        assert biggest in at_target
        # Seen from above with the bow up, device 193-198 is just left of centre (port).
        assert biggest.col < (config.image_width_px - 1) / 2 and biggest.y_m > 2.4
