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


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@settings(max_examples=60)
@given(st.lists(st.sampled_from(["a", "b.csv", "..", ".", "in.npy", "d", "", " ", "x y"]),
                min_size=0, max_size=4))
def test_output_paths_are_checked_never_crash(tmp_path_factory, parts):
    """Any output path a user may type: a Path back, or a one-line ConfigError; the input and
    files already there are never touched."""
    from vsvision.errors import ConfigError
    from vsvision.io import check_output_file

    root = tmp_path_factory.mktemp("paths")
    (root / "in.npy").write_bytes(b"data")
    (root / "d").mkdir()
    path = "/".join(parts)
    target = str(root / path) if path.strip() else path
    try:
        p = check_output_file(target, (str(root / "in.npy"),))
        assert not p.exists() or p.is_file()
    except ConfigError as exc:
        assert "\n" not in str(exc)
    assert (root / "in.npy").read_bytes() == b"data"
