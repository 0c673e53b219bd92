"""MapConfig.sample_from: which phases' PAH readings place the sample waypoint, declared once
beside the map that holds the phases (pProbMapper's table is made from it)."""
import numpy as np
import pytest

from auvplume.probmap import SURVEY, FluorescenceMap, MapConfig


def test_survey_keeps_only_the_survey_readings_and_all_keeps_both():
    fmap = FluorescenceMap()
    for i in range(5):
        fmap.add_pah(float(i), 0.0, 1.0, "search", time=float(i))
    for i in range(3):
        fmap.add_pah(50.0 + i, 9.0, 7.0, "survey", time=10.0 + i)
    survey = MapConfig(sample_from="survey").sample_phase
    xy, values = fmap.pah_readings(survey)
    assert survey == SURVEY and xy.tolist() == [[50.0, 9.0], [51.0, 9.0], [52.0, 9.0]]
    assert values.tolist() == [7.0] * 3 and fmap.pah_times(survey).tolist() == [10.0, 11.0, 12.0]
    xy, values = fmap.pah_readings(MapConfig().sample_phase)        # the default: the thesis' "all"
    assert len(xy) == 8 and np.count_nonzero(values == 1.0) == 5


def test_another_word_is_refused():
    with pytest.raises(ValueError, match="sample_from"):
        MapConfig(sample_from="search")
