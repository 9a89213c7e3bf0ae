from pathlib import Path

import pytest
from pydantic import ValidationError

from service.settings import Settings, is_loopback


def _only_message(err: ValidationError) -> str:
    (e,) = err.errors()
    return str(e["msg"])


def test_defaults_bind_loopback_without_keys(tmp_path: Path) -> None:
    s = Settings(data_dir=tmp_path)
    assert (s.host, s.port, s.api_keys) == ("127.0.0.1", 8000, [])
    assert s.db_path == tmp_path.resolve() / "sigmaq.sqlite3"


def test_environment_variables_configure_every_field(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("SIGMAQ_DATA_DIR", str(tmp_path / "d"))
    monkeypatch.setenv("SIGMAQ_HOST", "0.0.0.0")
    monkeypatch.setenv("SIGMAQ_PORT", "9001")
    monkeypatch.setenv("SIGMAQ_MAX_UPLOAD_BYTES", "1234")
    monkeypatch.setenv("SIGMAQ_MAX_CELLS", "77")
    monkeypatch.setenv("SIGMAQ_WORKERS", "3")
    monkeypatch.setenv("SIGMAQ_API_KEYS", "alpha, beta,")
    s = Settings()
    assert s.data_dir == (tmp_path / "d").resolve()
    assert s.data_dir.is_dir()
    assert (s.host, s.port, s.max_upload_bytes, s.max_cells, s.workers) == (
        "0.0.0.0",
        9001,
        1234,
        77,
        3,
    )
    assert [k.get_secret_value() for k in s.api_keys] == ["alpha", "beta"]


def test_keyword_arguments_override_the_environment(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("SIGMAQ_PORT", "9001")
    assert Settings(data_dir=tmp_path, port=9002).port == 9002


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("max_upload_bytes", 0, "Input should be greater than 0"),
        ("max_cells", -1, "Input should be greater than 0"),
        ("workers", 0, "Input should be greater than 0"),
        ("chunk_rows", 0, "Input should be greater than 0"),
        ("port", 70000, "Input should be less than or equal to 65535"),
    ],
)
def test_limits_that_are_not_positive_fail_fast(
    tmp_path: Path, field: str, value: int, message: str
) -> None:
    with pytest.raises(ValidationError) as info:
        Settings(data_dir=tmp_path, **{field: value})
    assert _only_message(info.value) == message


def test_binding_beyond_loopback_without_keys_is_refused(tmp_path: Path) -> None:
    msg = (
        "Value error, refusing to bind to '0.0.0.0' without API keys: set SIGMAQ_API_KEYS "
        "(comma-separated) or bind to 127.0.0.1"
    )
    with pytest.raises(ValidationError) as info:
        Settings(data_dir=tmp_path, host="0.0.0.0")
    assert _only_message(info.value) == msg


def test_binding_beyond_loopback_with_a_key_is_allowed(tmp_path: Path) -> None:
    assert Settings(data_dir=tmp_path, host="0.0.0.0", api_keys="k").host == "0.0.0.0"


def test_a_data_directory_below_a_file_fails_fast(tmp_path: Path) -> None:
    (tmp_path / "f").write_text("x")
    with pytest.raises(ValidationError) as info:
        Settings(data_dir=tmp_path / "f" / "data")
    assert _only_message(info.value) == (
        f"Value error, data directory {str(tmp_path / 'f' / 'data')!r} must be a writable "
        "directory: Not a directory"
    )


def test_a_data_directory_that_is_a_file_fails_fast(tmp_path: Path) -> None:
    (tmp_path / "f").write_text("x")
    with pytest.raises(ValidationError) as info:
        Settings(data_dir=tmp_path / "f")
    assert _only_message(info.value) == (
        f"Value error, data directory {str(tmp_path / 'f')!r} must be a writable directory: "
        "File exists"
    )


@pytest.mark.parametrize(
    ("host", "expected"),
    [
        ("127.0.0.1", True),
        ("127.1.2.3", True),
        ("::1", True),
        ("[::1]", True),
        ("localhost", True),
        ("0.0.0.0", False),
        ("::", False),
        ("10.0.0.5", False),
        ("example.com", False),
    ],
)
def test_loopback_hosts_are_recognised(host: str, expected: bool) -> None:
    assert is_loopback(host) is expected


def test_artifacts_default_to_the_data_directory(tmp_path: Path) -> None:
    artifacts = Settings(data_dir=tmp_path).artifacts
    assert artifacts.local
    assert artifacts.root == str(tmp_path.resolve())


def test_the_artifacts_url_comes_from_the_environment(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("SIGMAQ_ARTIFACTS_URL", f"file://{tmp_path}/shared")
    artifacts = Settings(data_dir=tmp_path / "d").artifacts
    assert artifacts.local
    assert artifacts.root == f"{tmp_path}/shared"


def test_an_artifacts_url_of_an_unknown_protocol_fails_fast(tmp_path: Path) -> None:
    with pytest.raises(ValidationError, match="SIGMAQ_ARTIFACTS_URL 'nosuch://x' cannot be"):
        Settings(data_dir=tmp_path, artifacts_url="nosuch://x")
