"""docs/config.md is the validator's schema, complete and current."""

import json
import re
import tomllib
from pathlib import Path

import pytest

from adaptarm.experiments.compare import CompareConfig
from adaptarm.experiments.config import ScenarioConfig
from adaptarm.experiments.configdoc import config_reference, model_sections, undocumented_fields
from adaptarm.experiments.sweep import SweepConfig

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "config.md"


def test_docs_config_md_is_up_to_date():
    assert DOC.read_text(encoding="utf-8") == config_reference(), (
        "docs/config.md is out of date: regenerate it with `adaptarm schema --markdown > docs/config.md`")


def test_every_key_has_a_description():
    assert undocumented_fields() == []


def _sections(text: str) -> list[tuple[str, str]]:
    """(heading line, the table under it) of every ``###`` section."""
    parts = re.split(r"^### ", text, flags=re.M)
    return [(p.splitlines()[0], p) for p in parts[1:]]


@pytest.mark.parametrize("root", [ScenarioConfig, SweepConfig, CompareConfig])
def test_every_schema_key_and_allowed_value_is_in_the_reference(root):
    """Read the JSON Schema (not the models the generator walks): every property of every
    table and every allowed value (enum/const) appears in the reference."""
    text = DOC.read_text(encoding="utf-8")
    schema = root.model_json_schema()
    defs = dict(schema.get("$defs", {}), __root__=schema)
    for name, d in defs.items():
        for key, prop in d.get("properties", {}).items():
            assert f"| `{key}` |" in text, f"{name}.{key} missing"
            blobs = [prop] + prop.get("anyOf", []) + prop.get("oneOf", [])
            for b in blobs:
                for v in b.get("enum", []) + ([b["const"]] if "const" in b else []):
                    assert json.dumps(v) in text, f"{name}.{key}: allowed value {v!r} missing"


FREE_TABLES = {("robot", "lock"), ("robot", "hold"), ("solver", "env_kwargs")}  # tables of user-chosen names


def _flat_keys(data: dict, prefix: str = ""):
    for k, v in data.items():
        if isinstance(v, dict) and (prefix, k) not in FREE_TABLES and not prefix.startswith("controllers"):
            yield from _flat_keys(v, f"{prefix}.{k}" if prefix else k)
        elif isinstance(v, list) and v and all(isinstance(i, dict) for i in v):
            for item in v:
                yield from _flat_keys(item, f"{prefix}.{k}" if prefix else k)
        else:
            yield prefix, k


@pytest.mark.parametrize("path", sorted((ROOT / "configs").glob("*.toml")), ids=lambda p: p.name)
def test_every_key_of_the_shipped_configs_is_documented_under_its_table(path):
    data = tomllib.loads(path.read_text())
    sections = _sections(DOC.read_text(encoding="utf-8"))
    for table, key in _flat_keys(data):
        if table.startswith("controllers"):
            continue
        want = f"`[{table}]`" if table else "top level"
        want_array = f"`[[{table}]]`"
        found = [body for head, body in sections if (want in head or want_array in head)
                 and f"| `{key}` |" in body]
        assert found, f"{path.name}: {table or 'top level'}.{key} is not documented under its table"


def test_sections_cover_every_table_of_the_models():
    heads = "\n".join(h for h, _ in _sections(DOC.read_text(encoding="utf-8")))
    for root in (ScenarioConfig, SweepConfig, CompareConfig):
        for p, _, array in model_sections(root):
            if p:
                assert (f"`[[{p}]]`" if array else f"`[{p}]`") in heads, p


@pytest.mark.parametrize("page", [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))], ids=lambda p: p.name)
def test_relative_links_of_the_docs_resolve(page):
    text = page.read_text(encoding="utf-8")
    for target in re.findall(r"\]\(([^)#\s]+)\)", text):
        if "://" in target:
            continue
        assert (page.parent / target).exists(), f"{page.name}: link to {target} goes nowhere"
