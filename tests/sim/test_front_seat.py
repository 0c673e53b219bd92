"""The vehicle's front seat (auvplume.sim.vehicle.FrontSeat): it follows the helm in control,
stops when parked or handed back, and aborts for good when the helm falls silent."""
import pytest

from auvplume.sim.vehicle import HELM_SILENT, FrontSeat, FrontSeatConfig


def helm_in_control(timeout=30.0, at=100.0) -> FrontSeat:
    seat = FrontSeat(FrontSeatConfig(helm_timeout_s=timeout))
    seat.control(True, at)
    for decision, value in (("heading", 90.0), ("speed", 1.5), ("depth", 30.0)):
        seat.command(decision, value, at)
    return seat


def test_it_flies_the_helms_last_command_until_the_timeout():
    seat = helm_in_control()
    assert seat.decide(129.0) == (90.0, 1.5, 30.0)
    seat.command("heading", 180.0, 129.0)           # any decision keeps the helm alive
    assert seat.decide(158.0) == (180.0, 1.5, 30.0) and seat.aborted is None


def test_a_silent_helm_aborts_the_vehicle_for_good():
    seat = helm_in_control(timeout=30.0)
    assert seat.decide(130.5) == (None, 0.0, 0.0)    # stop, hold the heading, surface
    assert seat.aborted == HELM_SILENT
    seat.command("speed", 1.5, 131.0)               # a helm back from the dead does not undo it
    seat.control(True, 131.0)
    assert seat.decide(131.0) == (None, 0.0, 0.0)


def test_the_silence_counts_from_when_the_helm_got_control():
    seat = FrontSeat(FrontSeatConfig(helm_timeout_s=10.0))
    assert seat.decide(1000.0) == (None, 0.0, None)  # parked since start: no abort, stopped
    seat.control(True, 1000.0)
    assert seat.decide(1009.0) == (None, 0.0, None) and seat.aborted is None
    assert seat.decide(1010.5)[2] == 0.0 and seat.aborted == HELM_SILENT


def test_a_helm_that_hands_control_back_is_not_silent():
    seat = helm_in_control(timeout=5.0)
    seat.control(False, 101.0)                      # MOOS_MANUAL_OVERRIDE = true: mission over
    assert seat.decide(500.0) == (None, 0.0, None) and seat.aborted is None


def test_the_timeout_has_a_bound():
    with pytest.raises(ValueError):
        FrontSeatConfig(helm_timeout_s=0.0)
