"""params/yaml_load.py: libyaml's parser gives the documents yaml.safe_load gives (the repository's YAML files,
random documents, the YAML 1.1 scalars whose types are the resolver's), and refuses malformed text with a
YAMLError that names the line, as the loaders' callers report it."""
from pathlib import Path

import pytest
import yaml
from hypothesis import given, settings, strategies as st

from params.yaml_load import safe_load

ROOT = Path(__file__).resolve().parents[1]
FILES = sorted(p for d in ("params", "sim_bridge/profiles", "tools") for p in (ROOT / d).rglob("*.yaml"))


def test_the_pinned_pyyaml_has_libyaml():
    assert yaml.__with_libyaml__      # else safe_load falls back to the pure-Python parser (same documents)


@pytest.mark.parametrize("path", FILES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_yaml_file_of_the_repository_loads_the_same(path):
    text = path.read_text()
    assert safe_load(text) == yaml.safe_load(text)


SCALARS = ["1e3", "1.0e+3", "0x1F", "0o17", "017", "1_000", ".inf", "-.Inf", ".nan", "yes", "No", "on", "~", "null",
           "2026-12-18", "1:30", "+12", "-0.0", "'quoted'", '"a\\tb"', "3.", ".5", "0b101"]


@pytest.mark.parametrize("scalar", SCALARS)
def test_the_resolvers_scalars_are_the_same(scalar):
    text = f"key: {scalar}\nlist: [{scalar}, {scalar}]\n"
    a, b = safe_load(text), yaml.safe_load(text)
    assert repr(a) == repr(b)           # repr: NaN is not equal to itself


leaves = st.one_of(st.none(), st.booleans(), st.integers(), st.floats(allow_nan=False), st.text(max_size=12))
documents = st.recursive(leaves, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                         st.dictionaries(st.text(max_size=6), inner, max_size=4)),
                         max_leaves=20)


@settings(max_examples=150, deadline=None)
@given(documents, st.booleans())
def test_random_documents_load_the_same(doc, flow):
    text = yaml.safe_dump(doc, default_flow_style=flow)
    assert safe_load(text) == yaml.safe_load(text) == doc


@pytest.mark.parametrize("text", ["a: [1, 2\nb: 3\n", "a: 1\n  b: 2\n", "- a\nb: c\n", "a: 'open\n", "key: value\n\t- x\n"])
def test_malformed_text_is_a_yaml_error_with_its_line(text):
    with pytest.raises(yaml.YAMLError) as fast:
        safe_load(text)
    with pytest.raises(yaml.YAMLError) as pure:
        yaml.safe_load(text)
    assert fast.value.problem_mark.line == pure.value.problem_mark.line
