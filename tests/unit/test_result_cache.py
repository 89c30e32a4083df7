"""The API's cache of encoded results (api/cache.py): least recently used first out, within
a byte budget; a body larger than the budget is served but not kept."""

from __future__ import annotations

import pytest

from api.cache import ResultCache


def _maker(calls: list[str], body: bytes):  # noqa: ANN202 (a callable)
    def make() -> bytes:
        calls.append(body.decode()[:1])
        return body

    return make


def test_the_least_recently_used_bodies_leave_first_within_the_budget() -> None:
    cache, calls = ResultCache(max_bytes=10), []
    assert cache.get_or_make("a", _maker(calls, b"aaaa")) == b"aaaa"
    assert cache.get_or_make("b", _maker(calls, b"bbbb")) == b"bbbb"
    assert cache.get_or_make("a", _maker(calls, b"xxxx")) == b"aaaa"  # kept: not made again
    cache.get_or_make("c", _maker(calls, b"cccc"))  # 12 bytes: b, the least recent, leaves
    assert cache.size == 8
    assert cache.get_or_make("a", _maker(calls, b"xxxx")) == b"aaaa"
    assert cache.get_or_make("b", _maker(calls, b"bbbb")) == b"bbbb"
    assert calls == ["a", "b", "c", "b"]


def test_a_body_over_the_budget_is_served_and_not_kept() -> None:
    cache, calls = ResultCache(max_bytes=3), []
    assert cache.get_or_make("big", _maker(calls, b"big body")) == b"big body"
    assert cache.get_or_make("big", _maker(calls, b"big body")) == b"big body"
    assert calls == ["b", "b"] and cache.size == 0
    with pytest.raises(ValueError, match="max_bytes=-1"):
        ResultCache(max_bytes=-1)
