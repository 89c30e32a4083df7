"""The embedded broker: the app's own Redis server on a unix socket, shared by processes."""

from __future__ import annotations

from pathlib import Path

import redis

from services.settings import Settings
from workers import embedded_broker as eb


def test_started_once_found_by_others_and_stopped(tmp_path: Path) -> None:
    first = eb.ensure(tmp_path)
    try:
        assert first.process is not None and first.url == f"redis+socket://{eb.socket_path(tmp_path)}"
        again = eb.ensure(tmp_path)  # another process would find it the same way
        assert again.process is None and again.url == first.url
        client = redis.Redis(unix_socket_path=str(eb.socket_path(tmp_path)))
        client.rpush("q", b"message")
        assert client.lpop("q") == b"message"
        client.close()
    finally:
        first.stop()
    assert not eb.is_up(eb.socket_path(tmp_path))
    assert (tmp_path / "log" / "broker.log").exists()


def test_long_var_paths_get_a_short_socket(tmp_path: Path) -> None:
    deep = tmp_path / ("d" * 60) / ("e" * 60)
    sock = eb.socket_path(deep)
    assert len(str(sock)) <= eb.MAX_SOCKET_PATH and sock != deep / "run" / "redis.sock"
    assert eb.socket_path(deep) == sock  # stable: every process finds the same one


def test_settings_choose_embedded_defaults_under_var(tmp_path: Path) -> None:
    s = Settings(var_dir=tmp_path)
    assert s.embedded_broker
    assert s.resolved_database_url() == f"sqlite:///{tmp_path / 'grip.db'}"
    assert s.resolved_blob_url() == (tmp_path / "blobs").as_uri()
    prod = Settings(var_dir=tmp_path, broker_url="redis://h:6379/0", blob_url="s3://b/p",
                    database_url="postgresql://u@h/db")
    assert not prod.embedded_broker and prod.resolved_blob_url() == "s3://b/p"
