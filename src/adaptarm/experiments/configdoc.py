"""The config-file reference, generated from the pydantic schema (``docs/config.md``).

Every key of a scenario, sweep and comparison file is documented where it is declared (an
attribute docstring in :mod:`adaptarm.experiments.config`; a leading ``[unit]`` gives its unit).
This module walks the models and writes one table per TOML table — key, type with its allowed
values and bounds, default, unit, meaning — so the reference cannot drift from what the
validator accepts (a test compares ``docs/config.md`` with :func:`config_reference`).

Regenerate with ``adaptarm schema --markdown > docs/config.md``.
"""

from __future__ import annotations

import json
import re
import types
import typing
from typing import Annotated, Literal, Union

import annotated_types as at
from pydantic import BaseModel
from pydantic.fields import FieldInfo
from pydantic_core import PydanticUndefined

__all__ = ["config_reference", "undocumented_fields", "model_sections"]

_UNIT = re.compile(r"^\[([^\]]+)\]\s*")


def _constraints(meta) -> tuple[list[str], list[int | None]]:
    """Bounds (``> 0``) and the length range ``[min, max]`` found in pydantic/annotated-types metadata."""
    bounds, length = [], [None, None]
    for m in meta:
        if isinstance(m, FieldInfo):
            b, ln = _constraints(m.metadata)
            bounds += b
            length = [ln[0] if ln[0] is not None else length[0], ln[1] if ln[1] is not None else length[1]]
        elif isinstance(m, at.Gt):
            bounds.append(f"> {m.gt:g}")
        elif isinstance(m, at.Ge):
            bounds.append(f"≥ {m.ge:g}")
        elif isinstance(m, at.Lt):
            bounds.append(f"< {m.lt:g}")
        elif isinstance(m, at.Le):
            bounds.append(f"≤ {m.le:g}")
        elif isinstance(m, at.MinLen) and m.min_length > 0:
            length[0] = m.min_length
        elif isinstance(m, at.MaxLen):
            length[1] = m.max_length
    return bounds, length


def _suffix(meta) -> str:
    bounds, (lo, hi) = _constraints(meta)
    text = "".join(f" {b}" for b in bounds)
    if lo is not None and lo == hi:
        text += f" (length {lo})"
    elif lo is not None and hi is not None:
        text += f" (length {lo}–{hi})"
    elif lo is not None:
        text += f" (length ≥ {lo})"
    elif hi is not None:
        text += f" (length ≤ {hi})"
    return text


def _is_model(tp) -> bool:
    return isinstance(tp, type) and issubclass(tp, BaseModel)


def _type(tp, meta=()) -> str:
    """A readable TOML-side type: ``number > 0``, ``"sign" | "sat"``, ``list of number``, …"""
    origin = typing.get_origin(tp)
    if origin is Annotated:
        base, *extra = typing.get_args(tp)
        return _type(base, list(meta) + extra)
    suffix = _suffix(meta)
    if origin is Literal:
        return " | ".join(json.dumps(a, ensure_ascii=False) for a in typing.get_args(tp)) + suffix
    if origin in (Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if all(_is_model(typing.get_args(a)[0] if typing.get_origin(a) is Annotated else a) for a in args):
            return "table (one of the kinds below)"
        return " or ".join(_type(a) for a in args) + suffix
    if origin in (list, tuple) or tp in (list, tuple):
        args = typing.get_args(tp)
        if origin is tuple and args and args[-1] is not Ellipsis:
            return "[" + ", ".join(_type(a) for a in args) + "]" + suffix
        if args and _is_model(args[0]):
            return "array of tables" + suffix
        inner = _type(args[0]) if args else "values"
        return f"list of {inner}{suffix}"
    if origin is dict:
        _, v = typing.get_args(tp)
        return f"table of name = {_type(v)}{suffix}"
    if _is_model(tp):
        return "table"
    names = {float: "number", int: "integer", str: "string", bool: "boolean", dict: "table"}
    return names.get(tp, getattr(tp, "__name__", str(tp))) + suffix


def _default(f: FieldInfo) -> str:
    if f.is_required():
        return "required"
    d = f.default
    if d is PydanticUndefined:
        return "—"
    if d is None:
        return "unset"
    if isinstance(d, BaseModel):
        return "(table below)"
    if isinstance(d, bool):
        return "`true`" if d else "`false`"
    if isinstance(d, (tuple, list)):
        return "`" + json.dumps(list(d), ensure_ascii=False) + "`"
    if isinstance(d, dict):
        return "`{}`" if not d else "`" + json.dumps(d) + "`"
    return "`" + (json.dumps(d, ensure_ascii=False) if isinstance(d, str) else repr(d)) + "`"


def _submodels(tp) -> list[type[BaseModel]]:
    """The models a field's values are tables of (several for a discriminated union)."""
    origin = typing.get_origin(tp)
    if origin is Annotated:
        return _submodels(typing.get_args(tp)[0])
    if _is_model(tp):
        return [tp]
    if origin in (Union, types.UnionType, list):
        out = []
        for a in typing.get_args(tp):
            out += _submodels(a)
        return out
    return []


def _selector(model: type[BaseModel]) -> str:
    for key in ("model", "type"):
        f = model.model_fields.get(key)
        if f is not None and typing.get_origin(f.annotation) is Literal:
            return f'{key} = {json.dumps(typing.get_args(f.annotation)[0])}'
    return ""


def model_sections(model: type[BaseModel], path: str = ""):
    """Yield ``(path, model, is_array)`` for the model and every table nested in it."""
    yield path, model, False
    for name, f in model.model_fields.items():
        subs = _submodels(f.annotation)
        array = typing.get_origin(f.annotation) is list
        sub_path = f"{path}.{name}" if path else name
        for sub in subs:
            for p, m, arr in model_sections(sub, sub_path):
                yield p, m, arr or (array and p == sub_path)


def _escape(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def _table(model: type[BaseModel]) -> list[str]:
    rows = ["| key | type and allowed values | default | unit | meaning |", "|---|---|---|---|---|"]
    for name, f in model.model_fields.items():
        desc = f.description or ""
        m = _UNIT.match(desc)
        unit, meaning = (m.group(1), desc[m.end():]) if m else ("—", desc)
        typ = _type(f.annotation, f.metadata)
        rows.append(f"| `{name}` | {_escape(typ)} | {_default(f)} | {_escape(unit)} | {_escape(meaning)} |")
    return rows


def _file_section(title: str, intro: str, model: type[BaseModel]) -> list[str]:
    out = [f"## {title}", "", intro, ""]
    groups: dict = {}  # one table per model: a model used at several paths lists them all
    for path, m, array in model_sections(model):
        key = (m, _parent(path))
        entry = groups.setdefault(key, [])
        if (path, array) not in entry:
            entry.append((path, array))
    for (m, _), places in groups.items():
        titles = ", ".join(_title(p, a) for p, a in places)
        sel = _selector(m)
        out += [f"### {titles}" + (f" — {sel}" if sel and places[0][0] else ""), ""]
        if m.__doc__ and places[0][0]:
            out += [" ".join(m.__doc__.split()), ""]
        out += _table(m) + [""]
    return out


def _parent(path: str) -> str:
    return path.rpartition(".")[0]


def _title(path: str, array: bool) -> str:
    return f"`[[{path}]]`" if array else f"`[{path}]`" if path else "top level"


def config_reference() -> str:
    """The complete reference of scenario, sweep and comparison files, as Markdown."""
    from .compare import CompareConfig
    from .config import ScenarioConfig
    from .sweep import SweepConfig

    lines = [
        "# Config file reference",
        "",
        "Generated from the validator's schema by `adaptarm schema --markdown` (a test fails when this",
        "file is out of date). Every key below is checked when a file is loaded: unknown keys, wrong",
        "types, NaN/inf and values outside the bounds are one-line errors naming the key (exit 2).",
        "`adaptarm schema [scenario|sweep|comparison]` prints the same schema as JSON Schema for editors.",
        "",
        "Gains given as `scalar, diagonal list or full SPD matrix` are checked against the robot's task",
        "dimension when the scenario is built. Relative file paths are relative to the file they are in.",
        "",
    ]
    lines += _file_section("Scenario files", "`adaptarm simulate FILE` (and the base of sweeps and comparisons).",
                           ScenarioConfig)
    lines += _file_section("Sweep files", "`adaptarm sweep FILE`: a base scenario and the fields to vary.", SweepConfig)
    lines += _file_section("Comparison files", "`adaptarm compare FILE`: several controllers on one base scenario.",
                           CompareConfig)
    return "\n".join(lines).rstrip() + "\n"


def undocumented_fields() -> list[str]:
    """Every key of the three file kinds that has no description (should be empty)."""
    from .compare import CompareConfig
    from .config import ScenarioConfig
    from .sweep import SweepConfig

    missing = []
    for root in (ScenarioConfig, SweepConfig, CompareConfig):
        for path, m, _ in model_sections(root):
            for name, f in m.model_fields.items():
                if not f.description:
                    missing.append(f"{root.__name__}:{path + '.' if path else ''}{name}")
    return missing
