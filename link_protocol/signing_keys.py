"""MAVLink 2 signing keys for ``--signing-key FILE``.

The file holds the 32-byte secret key either as 32 raw bytes or as 64 hexadecimal characters
(surrounding whitespace and a trailing newline allowed). Anything else is refused with a message
that says what was found and what is expected.
"""

from __future__ import annotations

import binascii
import hashlib
from pathlib import Path

KEY_LEN = 32


class SigningKeyError(ValueError):
    """The signing key file is missing, unreadable or not in one of the two accepted formats."""


def parse_signing_key(data: bytes, source: str = "key") -> bytes:
    """Return the 32-byte key from raw file contents (32 raw bytes or 64 hex characters)."""
    if len(data) == KEY_LEN:
        return bytes(data)
    text = data.strip()
    if len(text) == 2 * KEY_LEN:
        try:
            return binascii.unhexlify(text)
        except (binascii.Error, ValueError):
            raise SigningKeyError(
                f"signing key {source}: 64 characters but not hexadecimal; expected 32 raw bytes "
                "or 64 hex characters"
            ) from None
    raise SigningKeyError(
        f"signing key {source}: {len(data)} bytes; expected 32 raw bytes or 64 hex characters"
    )


def load_signing_key(path: str | Path) -> bytes:
    """Read and validate a signing key file; raise :class:`SigningKeyError` with a clear reason."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except FileNotFoundError:
        raise SigningKeyError(f"signing key file {str(p)!r} not found") from None
    except OSError as exc:
        raise SigningKeyError(f"signing key {p}: cannot read ({exc.strerror or exc})") from None
    return parse_signing_key(data, source=str(p))


#: The name ``sitl vehicle`` uses.
read_signing_key = load_signing_key


def key_from_passphrase(passphrase: str) -> bytes:
    """MAVProxy's ``signing setup <passphrase>`` key: SHA-256 of the passphrase."""
    return hashlib.sha256(passphrase.encode("utf-8")).digest()
