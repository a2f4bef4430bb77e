"""Timeline events executed inside the vehicle process (perturbations, faults, link faults).

:class:`harness.events.engine.EventEngine` is a :class:`harness.vehicle.VehiclePlugin`; ``sitl
vehicle --scenario FILE`` installs it with the scenario's vehicle-executed events. It also
answers MAV_CMD_INJECT_FAILURE and applies the wind/motor/payload SIM_* parameters at run time.
"""
