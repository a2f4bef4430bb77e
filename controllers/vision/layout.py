"""The marker field as the vision estimator uses it: ids, sizes and corners as arrays, and the
ArUco dictionary cut down to the ids in use.

The file (``scenarios/marker_field.json``), its frame and corner order are
:mod:`link_protocol.marker_layout`'s, read by the simulator's camera too, so both ends see the
same markers in the same places.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from link_protocol.marker_layout import DEFAULT_LAYOUT, MarkerField

__all__ = ["DEFAULT_LAYOUT", "MarkerLayout"]


@dataclass(frozen=True)
class MarkerLayout:
    dictionary_name: str
    ids: np.ndarray  # (M,) int
    sizes_m: np.ndarray  # (M,)
    corners_m: np.ndarray  # (M, 4, 3) marker-frame corners, ArUco order
    path: str = ""

    @classmethod
    def load(cls, path: str | Path = DEFAULT_LAYOUT) -> MarkerLayout:
        """The layout file as arrays (:class:`~link_protocol.marker_layout.MarkerLayoutError`,
        a ``ValueError``, names the file and key of a bad one)."""
        field = MarkerField.load(path)
        ms = field.markers
        ids = np.array([m.id for m in ms])
        s = np.array([m.size_m for m in ms])
        corners = np.array([m.corners_m() for m in ms], dtype=float).reshape(-1, 4, 3)
        return cls(field.dictionary, ids, s, corners, str(path))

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
