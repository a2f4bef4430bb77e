"""Vision-based state estimation for ``fly`` (issue 6).

- :mod:`.layout`: the marker field (the same JSON file the simulator renders).
- :mod:`.sources`: frame sources: the simulator's UDP stream (lockstep-safe) or ``cv2.VideoCapture``
  (device index, video file, stream URL).
- :mod:`.estimator`: ArUco detection + pose from the known layout, fused with the autopilot's
  attitude -> camera / CG position in the marker frame; optional optical-flow velocity.
- :mod:`.state_source`: ``fly --state-source vision``: replaces the autopilot's position,
  velocity and height in the :class:`~controllers.link.estimate.Estimate` the policy sees.

Like the rest of ``controllers``, nothing here imports ``harness`` or ``aircraft``.
"""
