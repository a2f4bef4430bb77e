"""``sitl run``: launch vehicle + controller for a scenario, record, plot and judge the run.

Imports :mod:`harness.scenario`; starts the vehicle and the controller as processes (never imports
:mod:`controllers`).
"""
