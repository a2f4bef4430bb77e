"""Valid-CRC semantic fuzzer for the simulated vehicle: ``python -m tools.fuzz``.

It starts a real ``sitl vehicle`` process (``python -m harness.cli vehicle``, paced at
``--speed`` x real time), measures the vehicle's sim/wall ratio for a while without input, then
sends ``--packets`` MAVLink 2 packets with correct CRCs and hostile field values
(:mod:`tools.fuzz.packets`, seeded by ``--seed``) over real UDP (or TCP), checks that the vehicle
still answers, stops it with SIGINT and reports: tracebacks in its output, its MAVLink counters
(``handler_errors``, rejections such as ``commands_denied`` or ``params_rejected``), the answers
it sent (COMMAND_ACK results, PARAM_VALUE, MISSION_ACK ...) and the sim/wall ratio fuzzed
against unfuzzed. Exit status 1 when the vehicle raised anything, died, stopped answering or
slowed below ``--min-ratio`` of its unfuzzed pace; 0 otherwise.

Half of the packets are messages the vehicle handles (its server's handler table, so new
handlers are fuzzed as soon as they exist), half any message of the common and ardupilotmega
dialects.
"""
