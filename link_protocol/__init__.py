"""What both ends of the MAVLink link share: the vehicle (``harness``) and the controller
(``fly``, ``controllers``) import it; it imports neither.

- :mod:`link_protocol.datagram`: MAVLink CRC, the whole-datagram decoder, the signing state
- :mod:`link_protocol.framing`: MAVLink 2 framing of outgoing messages (the vehicle's telemetry,
  fly's setpoints)
- :mod:`link_protocol.urls`: connection URLs in MAVSDK syntax (one parser for ``--mavlink`` and
  ``--connect``)
- :mod:`link_protocol.signing_keys`: signing key files (32 raw bytes or 64 hex characters)
- :mod:`link_protocol.modes`: PX4 and ArduCopter mode numbers as they go on the wire
- :mod:`link_protocol.frames`: the attitude conventions (quaternion, Euler, rotation, gravity)
- :mod:`link_protocol.camera_wire`: the simulator's camera frame datagrams
- :mod:`link_protocol.marker_layout`: the marker field file both the camera and the vision
  estimator read
- :mod:`link_protocol.cli_usage`: usage errors of ``sitl`` and ``fly`` in one style
"""
