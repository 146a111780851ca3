"""Key files of the authenticated link: generated once, private, refused when others may read them."""

from __future__ import annotations

import pytest

from link.errors import LinkValueError
from link.udp.key import create_key_file, default_key_path, fingerprint, load_or_create_key, read_key_file


def test_a_generated_key_file_is_private_and_read_back(tmp_path):
    path = tmp_path / "cfg" / "pneumatic-mpc" / "hil.key"
    key, created = load_or_create_key(path)
    assert created and len(key) == 64 and path.read_bytes().strip() == key
    assert path.stat().st_mode & 0o777 == 0o600 and path.parent.stat().st_mode & 0o777 == 0o700
    again, created = load_or_create_key(path)
    assert again == key and not created                   # never regenerated, never overwritten
    with pytest.raises(LinkValueError, match="exists already"):
        create_key_file(path)
    assert len(fingerprint(key)) == 12 and fingerprint(key) != fingerprint(b"x" * 64)


def test_a_key_file_others_may_read_or_too_short_or_missing_is_refused(tmp_path):
    path = tmp_path / "k"
    path.write_bytes(b"0123456789abcdef0123456789abcdef")
    path.chmod(0o644)
    with pytest.raises(LinkValueError, match="chmod 600"):
        read_key_file(path)
    path.chmod(0o600)
    assert read_key_file(path) == b"0123456789abcdef0123456789abcdef"
    path.write_bytes(b"short")
    with pytest.raises(LinkValueError, match="key_file.*16 bytes"):
        read_key_file(path)
    with pytest.raises(LinkValueError, match="key_file: cannot read"):
        read_key_file(tmp_path / "missing")


def test_the_default_key_lives_in_the_users_config_folder(monkeypatch, tmp_path):
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path))
    assert default_key_path() == tmp_path / "pneumatic-mpc" / "hil.key"
