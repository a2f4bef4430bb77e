"""The marker field file (``scenarios/marker_field.json``): ArUco markers on the ground plane, read
by both ends, the simulator's camera renderer (:mod:`harness.sensors.camera`) and ``fly``'s
vision estimator (:mod:`controllers.vision.layout`), so both see the same markers in the same
places.

Marker frame: local NED axes, origin on the ground below the vehicle's start point, ground at
``D = 0``. A marker's ``size_m`` is the outer edge of its black border; its top faces north, so the
ArUco corner order TL, TR, BR, BL is ``(n+s/2, e-s/2), (n+s/2, e+s/2), (n-s/2, e+s/2),
(n-s/2, e-s/2)``. ``texture`` (the simulator's ground: pixels per metre, half extent, seed) is
optional. A file that lacks a key or has a bad value raises :class:`MarkerLayoutError` naming the
file and the key.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

DEFAULT_LAYOUT = Path(__file__).resolve().parents[1] / "scenarios" / "marker_field.json"


class MarkerLayoutError(ValueError):
    """A marker field file that cannot be read (the message names the file and the key)."""


@dataclass(frozen=True)
class Marker:
    id: int
    n_m: float
    e_m: float
    size_m: float

    def corners_m(self) -> tuple[tuple[float, float, float], ...]:
        """The 4 corners (n, e, d) in the marker frame, ArUco order TL, TR, BR, BL (top = north)."""
        h = self.size_m / 2.0
        n, e = self.n_m, self.e_m
        return ((n + h, e - h, 0.0), (n + h, e + h, 0.0), (n - h, e + h, 0.0), (n - h, e - h, 0.0))


@dataclass(frozen=True)
class MarkerField:
    dictionary: str
    markers: tuple[Marker, ...]
    px_per_m: float
    half_extent_m: float
    texture_seed: int
    path: str = ""

    @classmethod
    def load(cls, path: str | Path = DEFAULT_LAYOUT) -> MarkerField:
        try:
            data = json.loads(Path(path).read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise MarkerLayoutError(f"marker layout {path}: cannot read it ({exc})") from None
        where = f"marker layout {path}"
        try:
            tex = data.get("texture", {})
            markers = tuple(
                Marker(int(m["id"]), float(m["n_m"]), float(m["e_m"]), float(m["size_m"]))
                for m in data["markers"]
            )
            return cls(
                dictionary=str(data["dictionary"]),
                markers=markers,
                px_per_m=float(tex.get("px_per_m", 480)),
                half_extent_m=float(tex.get("half_extent_m", 5.5)),
                texture_seed=int(tex.get("seed", 1)),
                path=str(path),
            )
        except KeyError as exc:
            raise MarkerLayoutError(
                f"{where}: missing key {exc} (see {DEFAULT_LAYOUT.name})"
            ) from None
        except (TypeError, ValueError, AttributeError) as exc:
            raise MarkerLayoutError(f"{where}: bad value ({exc})") from None

    def by_id(self) -> dict[int, Marker]:
        return {m.id: m for m in self.markers}
