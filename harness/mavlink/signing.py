"""MAVLink 2 signing keys: read a key file (32 raw bytes or 64 hex characters)."""

from __future__ import annotations

import hashlib
import os


class SigningKeyError(ValueError):
    pass


def parse_signing_key(data: bytes, source: str = "key") -> bytes:
    """32 raw bytes, or 64 hex characters (surrounding whitespace allowed)."""
    if len(data) == 32:
        return bytes(data)
    text = data.strip()
    if len(text) == 64:
        try:
            return bytes.fromhex(text.decode("ascii"))
        except (UnicodeDecodeError, ValueError):
            raise SigningKeyError(f"{source}: 64 characters but not hexadecimal") from None
    raise SigningKeyError(
        f"{source}: a signing key is 32 raw bytes or 64 hex characters, got {len(data)} bytes"
    )


def load_signing_key(path: str | os.PathLike) -> bytes:
    try:
        with open(path, "rb") as f:
            data = f.read(1024)
    except FileNotFoundError:
        raise SigningKeyError(f"signing key file {os.fspath(path)!r} not found") from None
    except OSError as exc:
        raise SigningKeyError(f"cannot read signing key file {os.fspath(path)!r}: {exc}") from None
    return parse_signing_key(data, os.fspath(path))


#: Alias used by the CLI.
read_signing_key = load_signing_key


def key_from_passphrase(passphrase: str) -> bytes:
    """MAVProxy's ``signing setup <passphrase>`` key: SHA-256 of the passphrase."""
    return hashlib.sha256(passphrase.encode("utf-8")).digest()
