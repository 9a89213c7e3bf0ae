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
