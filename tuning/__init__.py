"""Offline tuning of ``fly smp``'s learner on the simulated vehicle, in one process.

The commands ``sitl refine`` (episodic policy search on a learned primitive), ``sitl screen``
(many seeds of the hover bootstrap, for choosing priors) and ``sitl demo-fit`` (a readout fitted
to the PID baseline's demonstration) fly :class:`~controllers.policies.smp.SmpPolicy` against the
JSBSim vehicle through :mod:`tuning.simplified_loop`, without MAVLink: hundreds of episodes in
minutes. They are tuning aids; ``sitl run`` / ``sitl sweep`` (two processes over MAVLink in
lockstep) stay the judged path, and what they produce (a ``primitive.npz``) flies there with
``fly smp --load``.

Why a room of its own: it wires the controller's policy to the simulator's FDM and sensors, so it
imports both ``controllers`` and ``harness``, which never import each other; only ``sitl``'s
argument parser (``harness.cli``) imports :mod:`tuning.cli`, a declared entry point.
"""
