"""Flight dynamics: the JSBSim quadrotor behind a SI/NED/FRD interface."""
