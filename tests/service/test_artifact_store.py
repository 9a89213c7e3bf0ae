import io
import secrets

import fsspec
import numpy as np
import pytest

from service.artifact_store import ArtifactStore
from service.atomic import TEMP_PREFIX


@pytest.fixture(params=["local", "file", "memory"])
def store(request, tmp_path):
    if request.param == "local":
        yield ArtifactStore(None, tmp_path / "data")
    elif request.param == "file":
        yield ArtifactStore(f"file://{tmp_path}/shared", tmp_path / "unused")
    else:
        # A fresh root per test: the memory filesystem is one per process.
        root = f"/sigmaq-{secrets.token_hex(4)}"
        yield ArtifactStore(f"memory://{root}", tmp_path / "unused")
        memory = fsspec.filesystem("memory")
        if memory.exists(root):
            memory.rm(root, recursive=True)


def test_written_artifacts_read_back(store):
    store.write_json("models/md_0/metadata.json", {"b": 1, "a": [1.5]})
    assert store.read_bytes("models/md_0/metadata.json") == b'{"a":[1.5],"b":1}'
    arrays = {"count": np.arange(5.0), "indptr": np.array([0, 2, 5])}
    store.write_npz("models/md_0/arrays.npz", arrays)
    with np.load(io.BytesIO(store.read_bytes("models/md_0/arrays.npz"))) as back:
        np.testing.assert_array_equal(back["indptr"], arrays["indptr"])
    assert store.exists("models/md_0/arrays.npz")
    store.delete("models/md_0")
    assert not store.exists("models/md_0/arrays.npz")
    store.delete("models/md_0")  # nothing there: fine


def test_a_failed_write_leaves_the_old_artifact_and_no_temp_key(store, monkeypatch):
    store.write_bytes("policies/po_0/report.json", b"old")
    fs = store.fs

    def broken(*args, **kwargs):
        raise OSError("disk full")

    # The publish step fails after the bytes were written under the temp key.
    monkeypatch.setattr(fs, "mv", broken)
    monkeypatch.setattr("service.atomic.os.replace", broken)
    with pytest.raises(OSError, match="disk full"):
        store.write_bytes("policies/po_0/report.json", b"new")
    monkeypatch.undo()
    assert store.read_bytes("policies/po_0/report.json") == b"old"
    names = [p.rpartition("/")[2] for p in store.fs.find(store.root)]
    assert names == ["report.json"]


def test_leftover_temp_keys_are_removed(store):
    store.write_bytes("datasets/ds_0/source", b"log")
    store.fs.pipe_file(f"{store.root}/datasets/ds_0/{TEMP_PREFIX}abc-source", b"partial")
    assert store.remove_temp_files() == 1
    assert [p.rpartition("/")[2] for p in store.fs.find(store.root)] == ["source"]


@pytest.mark.parametrize("key", ["", "/etc/passwd", "a/../b", "a//b", "./a"])
def test_keys_cannot_leave_the_root(store, key):
    with pytest.raises(ValueError, match="relative path"):
        store.write_bytes(key, b"x")


def test_object_arrays_are_refused(store):
    with pytest.raises(TypeError, match="without pickle"):
        store.write_npz("m/a.npz", {"x": np.array([object()])})


def test_a_file_written_under_a_name_is_published_whole(store):
    with store.writing("datasets/ds_0/table.parquet") as tmp:
        tmp.write_bytes(b"rows")
        # Not visible before the block ends.
        assert not store.exists("datasets/ds_0/table.parquet")
    assert store.read_bytes("datasets/ds_0/table.parquet") == b"rows"
    assert store.local_path("datasets/ds_0/table.parquet").read_bytes() == b"rows"


def test_a_failed_block_publishes_nothing(store):
    def parse():
        with store.writing("datasets/ds_1/table") as tmp:
            tmp.write_bytes(b"half")
            raise RuntimeError("parse failed")

    with pytest.raises(RuntimeError, match="parse failed"):
        parse()
    assert not store.exists("datasets/ds_1/table")
    assert [p for p in store.fs.find(store.root) if "ds_1" in p] == []
    assert not list(store.cache.rglob("*table*"))


def test_a_remote_artifact_is_read_through_the_cache_and_deleted_with_it(tmp_path):
    root = f"/sigmaq-{secrets.token_hex(4)}"
    writer = ArtifactStore(f"memory://{root}", tmp_path / "writer")
    reader = ArtifactStore(f"memory://{root}", tmp_path / "reader")
    writer.write_npz("models/md_0/arrays.npz", {"x": np.arange(3)})
    path = reader.local_path("models/md_0/arrays.npz")
    assert path == tmp_path / "reader" / "cache" / "models" / "md_0" / "arrays.npz"
    with np.load(path) as back:
        np.testing.assert_array_equal(back["x"], [0, 1, 2])
    # The writer kept the file it published as its own cached copy.
    assert (tmp_path / "writer" / "cache" / "models" / "md_0" / "arrays.npz").is_file()
    reader.delete("models/md_0")
    assert not path.exists()
    assert not writer.exists("models/md_0/arrays.npz")
    fsspec.filesystem("memory").rm(root, recursive=True)


def test_names_list_one_folder(store):
    assert store.names("datasets") == []
    store.write_bytes("datasets/ds_b/source", b"1")
    store.write_bytes("datasets/ds_a/source", b"2")
    store.write_bytes("datasets/ds_a/table.parquet", b"3")
    assert store.names("datasets") == ["ds_a", "ds_b"]
    assert store.names("datasets/ds_a") == ["source", "table.parquet"]


def test_the_stamp_changes_with_the_bytes(store):
    store.write_bytes("datasets/ds_0/table.parquet", b"one")
    first = store.stamp("datasets/ds_0/table.parquet")
    assert first.startswith("3:")
    store.write_bytes("datasets/ds_0/table.parquet", b"three")
    assert store.stamp("datasets/ds_0/table.parquet").startswith("5:")
    with pytest.raises(FileNotFoundError):
        store.stamp("datasets/ds_9/table.parquet")


def test_stores_are_equal_by_url_and_data_dir(tmp_path):
    assert ArtifactStore(None, tmp_path) == ArtifactStore(None, tmp_path)
    assert hash(ArtifactStore(None, tmp_path)) == hash(ArtifactStore(None, tmp_path))
    assert ArtifactStore(None, tmp_path) != ArtifactStore("memory://x", tmp_path)


def test_the_async_writer_publishes_whole_or_not_at_all(store):
    import asyncio

    async def write(fail):
        async with store.writing_async("datasets/ds_2/source") as tmp:
            tmp.write_bytes(b"upload")
            if fail:
                raise RuntimeError("client went away")

    with pytest.raises(RuntimeError, match="went away"):
        asyncio.run(write(fail=True))
    assert not store.exists("datasets/ds_2/source")
    asyncio.run(write(fail=False))
    assert store.read_bytes("datasets/ds_2/source") == b"upload"
