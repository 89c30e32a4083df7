"""Passwords (argon2id) and bearer keys (random, stored as sha256, shown by prefix)."""

from __future__ import annotations

import hashlib
import secrets

from argon2 import PasswordHasher
from argon2.exceptions import InvalidHashError, VerificationError

KEY_PREFIX = "grip_"
PREFIX_CHARS = 12  # what lists show: "grip_" and 7 random characters
MIN_PASSWORD_CHARS = 8

_hasher = PasswordHasher()


def hash_password(password: str) -> str:
    if len(password) < MIN_PASSWORD_CHARS:
        raise ValueError(f"password must have at least {MIN_PASSWORD_CHARS} characters")
    return _hasher.hash(password)


def verify_password(stored_hash: str | None, password: str) -> bool:
    """True when `password` matches; False for no hash or a mismatch (constant effort)."""
    if not stored_hash:
        _hasher.hash(password)  # same cost as a real check: no timing hint that the user lacks one
        return False
    try:
        return _hasher.verify(stored_hash, password)
    except (VerificationError, InvalidHashError):
        return False


def hash_key(key: str) -> str:
    """The stored form of a bearer key. Keys carry 256 random bits, so a fast hash suffices
    (and keeps each request's lookup cheap)."""
    return hashlib.sha256(key.encode()).hexdigest()


def new_key() -> tuple[str, str, str]:
    """A fresh bearer key: (key, prefix shown in lists, stored hash)."""
    key = KEY_PREFIX + secrets.token_urlsafe(32)
    return key, key[:PREFIX_CHARS], hash_key(key)
