"""``sitl vehicle --instance N``: several vehicles side by side with each firmware's multi-vehicle
conventions, so that clients find instance N where they would find PX4's or ArduPilot's.

PX4 SITL (``px4 -i N``, ROMFS ``px4-rc.mavlink`` and ``rcS``): MAV_SYS_ID = N + 1; the offboard
API link sends to UDP 14540 + N (14549 for N > 9) from local port 14580 + N, the ground-station
link to UDP 14550 (every instance: one QGroundControl sees them all by system id) from local
port 18570 + N; each vehicle starts 3 N m north of the home (Gazebo's multi-vehicle spawn,
``sitl_multiple_run.sh``: y = 3 N). ArduPilot SITL (``-I N``): its first serial port is a TCP
server on 5760 + 10 N, SYSID_THISMAV = N + 1, the same home for every instance (as ``-I N``
without ``--home``).

The local ports are bound as PX4 binds them, so a second vehicle asked for an instance that
runs already fails at once, naming the port (:class:`InstanceError`); instance 0 without
``--instance`` keeps today's links (no local port bound), so vehicles of tests and sweeps that
send to a free port never collide.
"""

from __future__ import annotations

from dataclasses import dataclass

from harness.dynamics.frames import offset_lat_lon_deg
from harness.mavlink.links import Link, UdpOutLink

MAX_INSTANCE = 254  # system ids 1..255
PX4_OFFBOARD_REMOTE, PX4_OFFBOARD_LOCAL = 14540, 14580
PX4_GCS_REMOTE, PX4_GCS_LOCAL = 14550, 18570
ARDUPILOT_TCP = 5760
PX4_SPAWN_SPACING_M = 3.0


class InstanceError(ValueError):
    """An instance that cannot start (bad number, its port taken): the message says which."""


@dataclass(frozen=True)
class Instance:
    """Vehicle ``number`` of a ``flavor`` ("px4" or "ardupilot")."""

    number: int
    flavor: str = "px4"

    def __post_init__(self) -> None:
        if not 0 <= self.number <= MAX_INSTANCE:
            raise InstanceError(f"--instance must be 0..{MAX_INSTANCE}, got {self.number}")

    @property
    def system_id(self) -> int:
        return self.number + 1

    def params(self) -> dict[str, float]:
        """The system id parameter of the dialect."""
        name = "SYSID_THISMAV" if self.flavor == "ardupilot" else "MAV_SYS_ID"
        return {name: float(self.system_id)}

    @property
    def offboard_port(self) -> int:
        """PX4's offboard API port (MAVSDK's ``udpin://0.0.0.0:PORT``), ArduPilot's TCP port."""
        if self.flavor == "ardupilot":
            return ARDUPILOT_TCP + 10 * self.number
        return PX4_OFFBOARD_REMOTE + self.number if self.number <= 9 else 14549

    def link_urls(self) -> tuple[str, ...]:
        """What the links are (for messages); :meth:`open_links` opens them."""
        if self.flavor == "ardupilot":
            return (f"tcpin://0.0.0.0:{self.offboard_port}",)
        return (
            f"udpout://127.0.0.1:{self.offboard_port}",
            f"udpout://127.0.0.1:{PX4_GCS_REMOTE}",
        )

    def open_links(self) -> tuple[Link | str, ...]:
        """PX4: both UDP links with their local ports bound (raises :class:`InstanceError`
        naming a port that is taken); ArduPilot: its TCP server's URL (the vehicle's server
        opens it, :func:`harness.mavlink.urls.open_link` names a port in use)."""
        if self.flavor == "ardupilot":
            return self.link_urls()
        n = self.number
        ends = (
            (self.offboard_port, PX4_OFFBOARD_LOCAL + n, "offboard API"),
            (PX4_GCS_REMOTE, PX4_GCS_LOCAL + n, "ground station"),
        )
        links: list[Link] = []
        try:
            for remote, local, what in ends:
                url = f"udpout://127.0.0.1:{remote}"
                try:
                    links.append(
                        UdpOutLink("127.0.0.1", remote, url, bind_port=local, exclusive=True)
                    )
                except OSError as exc:
                    raise InstanceError(
                        f"PX4 instance {n}: UDP port {local} (the local end of its {what} link "
                        f"to {remote}) cannot be bound: {exc.strerror or exc}; another vehicle "
                        f"runs as instance {n}? Pick another --instance"
                    ) from None
        except InstanceError:
            for link in links:
                link.close()
            raise
        return tuple(links)

    def home(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        """Where this instance starts, given the home of instance 0."""
        if self.flavor == "ardupilot" or self.number == 0:
            return lat_deg, lon_deg
        return offset_lat_lon_deg(lat_deg, lon_deg, PX4_SPAWN_SPACING_M * self.number, 0.0)
