"""Blob stores: files on disk, and S3 (requests checked with botocore's Stubber)."""

from __future__ import annotations

import io
from pathlib import Path

import boto3
import pytest
from botocore.response import StreamingBody
from botocore.stub import ANY, Stubber

from services.store.blobs import (
    BlobNotFound,
    LocalBlobStore,
    S3BlobStore,
    check_key,
    open_blob_store,
)


def test_local_store_round_trip_ranges_and_cleanup(tmp_path: Path) -> None:
    store = LocalBlobStore(tmp_path / "blobs")
    src = tmp_path / "src.bin"
    data = bytes(range(256)) * 4000  # 1 MB: several read pieces
    src.write_bytes(data)
    assert store.put_file("orgs/1/sessions/abc.npz", src) == len(data)
    assert store.size("orgs/1/sessions/abc.npz") == len(data)
    assert store.read_bytes("orgs/1/sessions/abc.npz") == data
    assert b"".join(store.read("orgs/1/sessions/abc.npz", 300_000, 300_010)) == \
        data[300_000:300_010]
    assert b"".join(store.read("orgs/1/sessions/abc.npz", len(data) - 5)) == data[-5:]
    assert store.keys("orgs/1/") == ["orgs/1/sessions/abc.npz"]
    with store.local_path("orgs/1/sessions/abc.npz") as p:
        assert p.read_bytes() == data
    store.delete("orgs/1/sessions/abc.npz")
    assert not store.exists("orgs/1/sessions/abc.npz")
    assert list((tmp_path / "blobs").iterdir()) == []  # emptied directories go too
    with pytest.raises(BlobNotFound):
        store.size("orgs/1/sessions/abc.npz")
    store.delete("orgs/1/sessions/abc.npz")  # absent: no error


@pytest.mark.parametrize("key", ["../etc/passwd", "/abs", "a//b", "a/./b", "sp ace", ""])
def test_unsafe_keys_are_refused(key: str) -> None:
    with pytest.raises(ValueError, match="invalid blob key"):
        check_key(key)


def test_store_is_chosen_by_url(tmp_path: Path) -> None:
    assert isinstance(open_blob_store(tmp_path.as_uri()), LocalBlobStore)
    assert open_blob_store(tmp_path.as_uri()).root == tmp_path
    s3 = open_blob_store("s3://bucket/some/prefix")
    assert isinstance(s3, S3BlobStore) and (s3.bucket, s3.prefix) == ("bucket", "some/prefix")
    with pytest.raises(ValueError, match="GRIP_BLOB_URL"):
        open_blob_store("ftp://x")


def _body(data: bytes) -> StreamingBody:
    return StreamingBody(io.BytesIO(data), len(data))


def test_s3_store_requests(tmp_path: Path) -> None:
    client = boto3.client("s3", region_name="us-east-1", aws_access_key_id="k",
                          aws_secret_access_key="s")
    store = S3BlobStore("grip", "prod", client=client)
    src = tmp_path / "f.npz"
    src.write_bytes(b"0123456789")
    with Stubber(client) as stub:
        stub.add_response("put_object", {}, {"Bucket": "grip", "Key": "prod/orgs/1/f.npz",
                                             "Body": ANY, "ContentType": "text/csv"})
        stub.add_response("head_object", {"ContentLength": 10},
                          {"Bucket": "grip", "Key": "prod/orgs/1/f.npz"})
        stub.add_response("get_object", {"Body": _body(b"2345")},
                          {"Bucket": "grip", "Key": "prod/orgs/1/f.npz", "Range": "bytes=2-5"})
        stub.add_client_error("head_object", "404", http_status_code=404,
                              expected_params={"Bucket": "grip", "Key": "prod/orgs/1/gone"})
        stub.add_response("list_objects_v2", {"Contents": [{"Key": "prod/orgs/1/f.npz"}],
                                              "IsTruncated": False},
                          {"Bucket": "grip", "Prefix": "prod/orgs/"})
        assert store.put_file("orgs/1/f.npz", src, "text/csv") == 10
        assert store.size("orgs/1/f.npz") == 10
        assert b"".join(store.read("orgs/1/f.npz", 2, 6)) == b"2345"
        assert not store.exists("orgs/1/gone")
        assert store.keys("orgs/") == ["orgs/1/f.npz"]
        stub.assert_no_pending_responses()
