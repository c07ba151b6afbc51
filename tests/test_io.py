import pytest

from vsvision.errors import ConfigError
from vsvision.io import atomic_open, read_toml, write_text_atomic, write_toml_atomic


def test_atomic_write_keeps_old_file_on_failure(tmp_path):
    path = tmp_path / "out.txt"
    write_text_atomic(path, "old")
    with pytest.raises(RuntimeError), atomic_open(path) as fh:
        fh.write("half")
        raise RuntimeError("boom")
    assert path.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.txt"]


def test_atomic_write_survives_interrupt(tmp_path):
    path = tmp_path / "sub" / "out.txt"
    with pytest.raises(KeyboardInterrupt), atomic_open(path) as fh:
        fh.write("x")
        raise KeyboardInterrupt
    assert not path.exists() and list(path.parent.iterdir()) == []


def test_toml_round_trip_and_errors(tmp_path):
    write_toml_atomic(tmp_path / "a.toml", {"a": 1.5, "t": {"b": "x"}})
    assert read_toml(tmp_path / "a.toml") == {"a": 1.5, "t": {"b": "x"}}
    with pytest.raises(ConfigError, match="is a folder"):
        read_toml(tmp_path)
