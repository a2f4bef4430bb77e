"""The marker field: ArUco markers on the ground plane, read from the layout JSON.

Marker frame: local NED axes, origin on the ground below the vehicle's start point, ground at
``D = 0``. A marker's ``size_m`` is the outer edge of its black border; its top faces north, so the
ArUco corner order TL, TR, BR, BL is ``(n+s/2, e-s/2), (n+s/2, e+s/2), (n-s/2, e+s/2),
(n-s/2, e-s/2)``. The simulator (``harness/sensors/camera.py``) reads the same file.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

DEFAULT_LAYOUT = Path(__file__).resolve().parents[2] / "scenarios" / "marker_field.json"


@dataclass(frozen=True)
class MarkerLayout:
    dictionary_name: str
    ids: np.ndarray  # (M,) int
    sizes_m: np.ndarray  # (M,)
    corners_m: np.ndarray  # (M, 4, 3) marker-frame corners, ArUco order
    path: str = ""

    @classmethod
    def load(cls, path: str | Path = DEFAULT_LAYOUT) -> MarkerLayout:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
        ms = data["markers"]
        ids = np.array([int(m["id"]) for m in ms])
        n = np.array([float(m["n_m"]) for m in ms])
        e = np.array([float(m["e_m"]) for m in ms])
        s = np.array([float(m["size_m"]) for m in ms])
        h = s / 2.0
        z = np.zeros_like(n)
        corners = np.stack(
            [
                np.stack([n + h, e - h, z], 1),
                np.stack([n + h, e + h, z], 1),
                np.stack([n - h, e + h, z], 1),
                np.stack([n - h, e - h, z], 1),
            ],
            1,
        )
        return cls(data["dictionary"], ids, s, corners, str(path))

    def index_of(self) -> dict[int, int]:
        return {int(i): k for k, i in enumerate(self.ids)}

    def dictionary(self):
        """The predefined dictionary cut down to the ids in use (faster, fewer false hits).

        Only valid when the ids are 0..M-1 (then the cut dictionary keeps the same ids).
        """
        import cv2

        full = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary_name))
        m = int(self.ids.max()) + 1
        if m < full.bytesList.shape[0]:
            return cv2.aruco.Dictionary(full.bytesList[:m], full.markerSize, full.maxCorrectionBits)
        return full
