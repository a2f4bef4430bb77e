"""SIM_* parameters and the sensor configuration agree, and PARAM changes reach the sensors."""

from mavpeer import free_udp_port

from harness.sensors import SensorSuiteConfig
from harness.vehicle import SimulatedVehicle, VehicleConfig


def make_vehicle(**kwargs) -> SimulatedVehicle:
    links = (f"udpout://127.0.0.1:{free_udp_port()}",)
    return SimulatedVehicle(VehicleConfig(links=links, **kwargs))


def test_noise_free_vehicle_reports_zero_sim_noise_params():
    vehicle = make_vehicle(sensors=SensorSuiteConfig.noise_free())
    try:
        assert vehicle.params.get("SIM_BARO_RND") == 0.0
        assert vehicle.params.get("SIM_RNG_RND") == 0.0
        assert vehicle.sensors.get("baro.noise_std_m") == 0.0
    finally:
        vehicle.close()


def test_explicit_param_overrides_config_and_later_changes_reach_sensors():
    vehicle = make_vehicle(sensors=SensorSuiteConfig.noise_free(), params={"SIM_BARO_RND": 0.3})
    try:
        assert vehicle.sensors.get("baro.noise_std_m") == 0.3
        vehicle.params.set("SIM_RNG_RND", 0.02)
        assert vehicle.sensors.get("rangefinder.noise_std_m") == 0.02
    finally:
        vehicle.close()
