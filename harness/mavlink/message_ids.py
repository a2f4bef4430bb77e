"""MAVLink message ids the vehicle sends (streams and replies).

Split off :mod:`harness.mavlink.telemetry` so that the scheduler and the encoders share one set
of numbers without importing each other.
"""

from __future__ import annotations

# message ids
HEARTBEAT = 0
SYS_STATUS = 1
SYSTEM_TIME = 2
PING = 4
GPS_RAW_INT = 24
ATTITUDE = 30
ATTITUDE_QUATERNION = 31
LOCAL_POSITION_NED = 32
GLOBAL_POSITION_INT = 33
MISSION_COUNT = 44
MISSION_ACK = 47
COMMAND_ACK = 77
HIGHRES_IMU = 105
FILE_TRANSFER_PROTOCOL = 110
TIMESYNC = 111
DISTANCE_SENSOR = 132
ALTITUDE = 141
BATTERY_STATUS = 147
AUTOPILOT_VERSION = 148
HOME_POSITION = 242
MESSAGE_INTERVAL = 244
EXTENDED_SYS_STATE = 245
STATUSTEXT = 253
PARAM_VALUE = 22
