"""The parameter protocol of :class:`~harness.mavlink.server.VehicleServer`:
PARAM_REQUEST_LIST (queued, sent PARAMS_PER_BURST per burst by the output side),
PARAM_REQUEST_READ, PARAM_SET (PX4 bytewise INT32 encoding where the dialect uses it; refused
values are echoed with the kept value) and the counted refusals.

A mixin of ``VehicleServer``; split off so that the parameter wire rules read in one place.
"""

from __future__ import annotations

from collections import deque

from harness.autopilot.params import MAV_PARAM_TYPE_INT32, ParamError, decode_wire
from harness.mavlink.server_constants import SEV_WARNING


class ParamProtocol:
    """PARAM_* messages (mixin of :class:`~harness.mavlink.server.VehicleServer`)."""

    # -- parameters
    def _param_value_frame(self, index: int) -> bytes:
        pt = self.params
        name = pt.name_at(index)
        spec = pt.spec(name)
        value = pt.wire_value(name) if self.conventions.param_bytewise else pt[name]
        return self.telemetry.param_value(name, value, spec.param_type, len(pt), index)

    def _on_param_request_list(self, m, src_sys, src_comp):
        self._param_queue = deque(range(len(self.params)))

    def _on_param_request_read(self, m, src_sys, src_comp):
        pt = self.params
        idx = int(m.param_index)
        if idx >= 0:
            if idx >= len(pt):
                self._param_rejected(f"param index {idx} out of range")
                return
        else:
            name = _param_name(m.param_id)
            if name not in pt:
                self._param_rejected(f"unknown parameter {name}")
                return
            idx = pt.index_of(name)
        self._replies.append(self._param_value_frame(idx))

    def _on_param_set(self, m, src_sys, src_comp):
        pt = self.params
        name = _param_name(m.param_id)
        if name not in pt:  # no PARAM_VALUE: there is none to echo (PX4 and ArduPilot alike)
            self._param_rejected(f"unknown parameter {name}")
            return
        spec = pt.spec(name)
        raw = float(m.param_value)
        bytewise = self.conventions.param_bytewise
        if bytewise and spec.param_type == MAV_PARAM_TYPE_INT32 and 1 <= int(m.param_type) <= 8:
            value = decode_wire(MAV_PARAM_TYPE_INT32, raw)
        else:
            value = raw
        try:
            pt.set(name, value)
        except ParamError as exc:  # NaN, out of bounds ...: the echo carries the kept value
            self._param_rejected(f"param set rejected: {exc}")
        self._replies.append(self._param_value_frame(pt.index_of(name)))

    def _param_rejected(self, reason: str) -> None:
        self.stats["params_rejected"] = self.stats.get("params_rejected", 0) + 1
        self._text(SEV_WARNING, reason)


def _param_name(raw) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return str(raw).split("\x00", 1)[0]
