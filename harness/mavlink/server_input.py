"""Input side of :class:`~harness.mavlink.server.VehicleServer`: read every link, parse
(whole UDP datagrams with the fast decoder, streams byte-wise), drop and count what is bad
(CRC, garbage, unknown ids, own echoes, unsigned, wrong target) and dispatch the rest to the
handler table. No input ever raises.

A mixin of ``VehicleServer`` (which owns the state); split off so that everything that decides
whether an incoming packet is handled reads in one place.
"""

from __future__ import annotations

import logging

from pymavlink.dialects.v20 import common as mavlink

from link_protocol.datagram import UNSIGNED_ALLOWED, DatagramParser

#: the server's logger (the name it had before the split)
log = logging.getLogger("harness.mavlink.server")


#: decoded as light messages (fields only, no pymavlink object) when no tap records frames:
#: the setpoint a controller sends every tick, read by its handler and nothing else
_LIGHT_IDS = frozenset({mavlink.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET})


def _allow_all(_mav, _msg_id) -> bool:
    return True  # decide after parsing, so that refusals are counted by message type


class InputDispatch:
    """Parsing, dropping and dispatch of input (mixin of
    :class:`~harness.mavlink.server.VehicleServer`)."""

    # ------------------------------------------------------------------ setup
    def _make_parser(self) -> mavlink.MAVLink:
        p = mavlink.MAVLink(None, srcSystem=self.system_id, srcComponent=self.component_id)
        p.robust_parsing = True
        if self.signing is not None:
            self.signing.install(p)  # shared: a replacement parser keeps the replay state
        return p

    def _new_decoder(self) -> DatagramParser:
        """A link's decoder; the per-tick setpoint light unless a tap wants each frame's bytes
        (``get_msgbuf``, which a light message does not keep). Signed links decode everything
        through pymavlink anyway (:meth:`DatagramParser.parse`)."""
        light = _LIGHT_IDS if self.tap is None else frozenset()
        return DatagramParser(self._make_parser(), light=light)

    # ------------------------------------------------------------------ input
    def poll(self, now_s: float) -> int:
        """Read and dispatch all pending input (never blocks). Returns setpoints accepted."""
        self._now_s = now_s
        n = 0
        for i, link in enumerate(self.links):
            datagram = link.kind in ("udpin", "udpout", "memory")  # memory: in-process
            for chunk in link.recv():
                decoder = self._parsers[i]  # _feed replaces a decoder whose parser raised
                n += self._feed(datagram, decoder, chunk)
                if datagram and decoder.drop_partial():
                    self.stats["malformed"] += 1  # the truncated rest of a frame
        return n

    def _feed(self, datagram: bool, decoder: DatagramParser, chunk: bytes) -> int:
        st = self.stats
        st["rx_bytes"] += len(chunk)
        try:
            # whole UDP datagrams: the fast decoder; streams: pymavlink's byte-wise parser
            msgs = decoder.parse(chunk) if datagram else decoder.mav.parse_buffer(chunk)
        except Exception:  # pymavlink should not raise with robust_parsing; never trust it
            st["parser_errors"] += 1
            idx = self._parsers.index(decoder)
            self._parsers[idx] = self._new_decoder()
            return 0
        if not msgs:
            return 0
        n = 0
        for m in msgs:
            n += self._dispatch(m)
        return n

    def _dispatch(self, m) -> int:
        st = self.stats
        msg_id = m.get_msgId()
        if msg_id < 0:  # BAD_DATA, or a good frame of an id the dialect lacks (MAVLink_unknown)
            if isinstance(m, mavlink.MAVLink_unknown):  # its id is -2 (MAVLINK_MSG_ID_UNKNOWN)
                st["unknown_msgid"] += 1
                return 0
            reason = str(getattr(m, "reason", ""))
            if "CRC" in reason:
                st["bad_crc"] += 1
            elif "prefix" in reason:
                st["garbage_chunks"] += 1
            elif "ignature" in reason:
                st["bad_signature"] += 1
            else:
                st["malformed"] += 1
            return 0
        st["rx_packets"] += 1
        if self.tap is not None:
            self.tap(bytes(m.get_msgbuf()))
        src_sys, src_comp = m.get_srcSystem(), m.get_srcComponent()
        if src_sys == self.system_id and src_comp == self.component_id:
            st["own_echo"] += 1
            return 0
        if self.signing_key is not None and msg_id not in UNSIGNED_ALLOWED and not m._signed:
            if m._header.incompat_flags & 1:
                st["bad_signature"] += 1
            else:
                st["unsigned_rejected"] += 1
            return 0
        handler = self._handlers.get(msg_id)
        if handler is None:
            st["ignored"] += 1
            return 0
        # addressing: 0 = broadcast
        ts = getattr(m, "target_system", None)
        if ts is None:
            ts = getattr(m, "target", None)
        if ts is not None and ts not in (0, self.system_id):
            st["wrong_target"] += 1
            return 0
        tc = getattr(m, "target_component", None)
        if tc is not None and tc not in (0, self.component_id):
            st["wrong_target"] += 1
            return 0
        try:
            return handler(m, src_sys, src_comp) or 0
        except Exception:  # a handler bug must not take the vehicle down
            st["handler_errors"] = st.get("handler_errors", 0) + 1
            log.exception("error handling %s", m.get_type())
            return 0
