"""The message, command and result numbers the vehicle's MAVLink endpoint handles, and its
limits (datagram size, parameter burst, STATUSTEXT severities, the drop counters).

Split off :mod:`harness.mavlink.server` so that the input, handler, parameter and output
modules share one set of numbers without importing each other.
"""

from __future__ import annotations

MAX_DATAGRAM = 1400
PARAMS_PER_BURST = 100
SEV_ERROR = 3
SEV_WARNING = 4
SEV_NOTICE = 5
SEV_INFO = 6

# ids of incoming messages we handle
_HEARTBEAT = 0
_PING = 4
_SET_MODE = 11
_PARAM_REQUEST_READ = 20
_PARAM_REQUEST_LIST = 21
_PARAM_SET = 23
_MISSION_ITEM = 39
_MISSION_REQUEST = 40
_MISSION_REQUEST_LIST = 43
_MISSION_COUNT = 44
_MISSION_CLEAR_ALL = 45
_MISSION_REQUEST_INT = 51
_REQUEST_DATA_STREAM = 66
_MANUAL_CONTROL = 69
_MISSION_ITEM_INT = 73
_COMMAND_INT = 75
_COMMAND_LONG = 76
_SET_ATTITUDE_TARGET = 82
_SET_POSITION_TARGET_LOCAL_NED = 84
_SET_POSITION_TARGET_GLOBAL_INT = 86
_FILE_TRANSFER_PROTOCOL = 110
_TIMESYNC = 111

_CMD_GET_MESSAGE_INTERVAL = 510
_CMD_SET_MESSAGE_INTERVAL = 511
_CMD_REQUEST_MESSAGE = 512
_CMD_REQUEST_AUTOPILOT_CAPABILITIES = 520
#: the commands whose param1 is a message id
_MESSAGE_ID_COMMANDS = frozenset(
    {_CMD_GET_MESSAGE_INTERVAL, _CMD_SET_MESSAGE_INTERVAL, _CMD_REQUEST_MESSAGE}
)
_MAX_MESSAGE_ID = 0xFFFFFF  # MAVLink 2 message ids have 24 bits
_MAX_REPORTED_MESSAGE_ID = 0xFFFF  # MESSAGE_INTERVAL.message_id is a uint16

# MAV_MISSION_TYPE (mission, geofence, rally points; ALL only for clearing) and MAV_MISSION_RESULT
_MISSION_TYPES = frozenset({0, 1, 2})
_MISSION_TYPE_ALL = 255
_MISSION_ACCEPTED = 0
_MISSION_UNSUPPORTED = 3
_MISSION_NO_SPACE = 4
_MISSION_INVALID_SEQUENCE = 13
_MISSION_MESSAGES = (
    _MISSION_ITEM, _MISSION_REQUEST, _MISSION_REQUEST_LIST, _MISSION_COUNT, _MISSION_CLEAR_ALL,
    _MISSION_REQUEST_INT, _MISSION_ITEM_INT,
)  # fmt: skip

_FTP_OPEN_OPCODES = frozenset({3, 4, 6, 11})  # ListDirectory, OpenFileRO, CreateFile, OpenFileWO
_FTP_ERR_UNKNOWN_COMMAND = 7
_FTP_ERR_FILE_NOT_FOUND = 10
_INT16_MAX = 32767

#: Counters that mean "input dropped" (reported in the periodic status line).
DROP_COUNTERS = (
    "bad_crc",
    "malformed",
    "garbage_chunks",
    "unknown_msgid",
    "wrong_target",
    "unsigned_rejected",
    "bad_signature",
    "parser_errors",
)
