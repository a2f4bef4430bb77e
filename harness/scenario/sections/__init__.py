"""One module per section of the scenario format (``docs/scenarios.md``): ``[scenario]``
(:mod:`.meta`), ``[vehicle]``, ``[controller]``, ``[[setpoints]]``, ``[[events]]`` (with the
event-type registry in :mod:`.event_types`) and ``criteria``.

Each parses and checks its own section; :mod:`harness.scenario.schema` is the one loader that
calls them in file order and builds the :class:`~harness.scenario.schema.Scenario`.
"""
