"""MAVLink 2 signing keys, loaded the same way by both processes.

A key file holds either the 32-byte secret as 64 hex digits, or a passphrase,
which is hashed with SHA-256 as MAVProxy's ``signing setup`` does
(``hashlib.sha256(passphrase.encode()).digest()``). Surrounding whitespace is
ignored. A key file that others can read or write (any group/other permission
bit) is refused, as ssh refuses a private key: a readable key is no secret.
"""

from __future__ import annotations

import hashlib
import os
import stat
from pathlib import Path


class SigningKeyError(ValueError):
    """The signing key file is missing, unreadable, empty or too open."""


def key_from_text(text: str) -> bytes:
    """64 hex digits -> those 32 bytes; anything else -> SHA-256 of the passphrase."""
    t = text.strip()
    if not t:
        raise SigningKeyError("the signing key is empty")
    if len(t) == 64:
        try:
            return bytes.fromhex(t)
        except ValueError:
            pass
    return hashlib.sha256(t.encode("utf-8")).digest()


def load_signing_key(path: str | Path) -> bytes:
    """Read and check a key file; errors name the file and the problem."""
    p = Path(path)
    try:
        st = p.stat()
    except OSError as exc:
        raise SigningKeyError(f"{p}: cannot read signing key file ({exc.strerror})") from exc
    if not stat.S_ISREG(st.st_mode):
        raise SigningKeyError(f"{p}: signing key file is not a regular file")
    if st.st_mode & 0o077:
        raise SigningKeyError(
            f"{p}: signing key file is accessible by others (mode {stat.S_IMODE(st.st_mode):04o}); "
            f"run: chmod 600 {p}"
        )
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise SigningKeyError(f"{p}: cannot read signing key file ({exc})") from exc
    try:
        return key_from_text(text)
    except SigningKeyError as exc:
        raise SigningKeyError(f"{p}: {exc}") from exc


def write_key_file(path: str | Path, text: str) -> Path:
    """Create a key file readable by its owner only (for tests and set-up)."""
    p = Path(path)
    fd = os.open(p, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(text)
    os.chmod(p, 0o600)
    return p
