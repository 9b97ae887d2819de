"""The floor z = 0 of both disk models: a stop event switchable by ``floor``, with the landing's names."""

from __future__ import annotations

from beermat_fmi.fmu_build.ode import OdeModel

FLOOR_NOTES = ("The floor z = 0 is a state event: afterwards the disk rests (outputs frozen) or, with "
               "terminate_on_landing, the simulation ends. A start below the floor is an error; a start on it "
               "moving down lands at the start time.")


def declare_floor(m: OdeModel, z) -> None:
    """The floor z = 0 as the stop event, switchable by ``floor``, with the landing's names."""
    m.event("floor_indicator", z, stop=True, unit="m",
            description="event indicator of the floor: the height z while flying, 1 once landed or without floor",
            switch="floor", switch_description="the floor z = 0 ends the flight (false: fly through it); a start "
                                               "below it is an error, one on it moving down lands at the start")
    m.stop_variables("landed", "t_landing", "terminate_on_landing", dict(
        stopped="the disk has landed on the floor", stop_time="time of the landing on the floor (0 while flying)",
        terminate="on landing terminate the simulation (false: the disk rests on the floor, outputs frozen)"))
