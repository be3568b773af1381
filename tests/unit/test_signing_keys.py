"""Signing key files: hex or passphrase, refused when others can read them."""

from __future__ import annotations

import hashlib
import os

import pytest
from hypothesis import given
from hypothesis import strategies as st

from quadcore.io.keyfile import SigningKeyError, key_from_text, load_signing_key, write_key_file


def test_hex_key_is_used_as_is(tmp_path):
    hexkey = "00ff" * 16
    p = write_key_file(tmp_path / "k", hexkey + "\n")
    assert load_signing_key(p) == bytes.fromhex(hexkey)


def test_passphrase_is_hashed_like_mavproxy(tmp_path):
    p = write_key_file(tmp_path / "k", "  correct horse battery staple \n")
    assert load_signing_key(p) == hashlib.sha256(b"correct horse battery staple").digest()


@given(st.text(min_size=1).filter(lambda t: t.strip()))
def test_every_key_is_32_bytes(text):
    assert len(key_from_text(text)) == 32


@pytest.mark.parametrize("mode", [0o644, 0o640, 0o604, 0o660])
def test_key_readable_by_others_is_refused(tmp_path, mode):
    p = write_key_file(tmp_path / "k", "secret")
    os.chmod(p, mode)
    with pytest.raises(SigningKeyError, match=r"accessible by others.*chmod 600"):
        load_signing_key(p)


def test_missing_and_empty_key_files(tmp_path):
    with pytest.raises(SigningKeyError, match="cannot read"):
        load_signing_key(tmp_path / "nope")
    with pytest.raises(SigningKeyError, match="empty"):
        load_signing_key(write_key_file(tmp_path / "e", "  \n"))
