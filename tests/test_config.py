import pytest
from hypothesis import given
from hypothesis import strategies as st
from pydantic import Field

from vsvision.config import Strict, validate
from vsvision.errors import ConfigError


class Inner(Strict):
    gain_per_s: float = Field(gt=0)


class Outer(Strict):
    name: str
    inner: Inner
    latency_s: float = Field(default=0.08, ge=0)


def test_valid():
    m = validate(Outer, {"name": "a", "inner": {"gain_per_s": 0.2}})
    assert m.inner.gain_per_s == 0.2 and m.latency_s == 0.08


@pytest.mark.parametrize("data, words", [
    ({"name": "a", "inner": {"gain_per_s": -1.0}}, "inner.gain_per_s"),
    ({"name": "a", "inner": {"gain_per_s": 1.0}, "extra": 1}, "unknown key 'extra'"),
    ({"name": "a"}, "missing key 'inner'"),
    ({"name": "a", "inner": {"gain_per_s": float("nan")}}, "inner.gain_per_s"),
    ({"name": "a", "inner": {"gain_per_s": "1"}}, "inner.gain_per_s"),
    ({"name": "a", "inner": {"gain_per_s": 1.0}, "latency_s": -0.1}, "latency_s"),
])
def test_errors_name_file_and_key(data, words):
    with pytest.raises(ConfigError) as exc:
        validate(Outer, data, "exp.toml")
    assert str(exc.value).startswith("exp.toml: ") and words in str(exc.value)
    assert "\n" not in str(exc.value)


@given(st.dictionaries(st.text(max_size=5), st.one_of(st.floats(), st.integers(), st.text(),
                                                        st.none()), max_size=4))
def test_random_mappings_either_validate_or_raise_config_error(data):
    try:
        validate(Outer, data, "f.toml")
    except ConfigError as exc:
        assert str(exc).startswith("f.toml: ")
