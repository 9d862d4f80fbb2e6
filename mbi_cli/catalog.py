"""What can be configured, generated from the schema: ``mbi plants`` and ``mbi config keys``.

Every key comes from the schema dataclasses themselves (:mod:`mbi_cli.config` and the plant's
sections, :mod:`mbi_cli.schema`): its type is what its checker accepts (the checker is asked,
so the listing never disagrees with the validation), its default is the schema's or, where
the plant gives one, the plant's (``PlantSpec.defaults``), its unit is read off the key's
name (``_s``: seconds, ...) or its description, and its line of documentation is the first
sentence of its entry in the section's ``Attributes`` docstring.
"""

from __future__ import annotations

import dataclasses
import inspect
import json
import re
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any

__all__ = [
    "ConfigKey",
    "PlantInfo",
    "config_keys",
    "config_summary",
    "format_keys",
    "format_plants",
    "plants",
]


@dataclass(frozen=True)
class PlantInfo:
    """One plant type of the registry, for ``mbi plants``."""

    name: str
    origin: str  #: "built in (module)", "entry point (module:attr, distribution)", ...
    description: str
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    error: str = ""  #: why its spec could not be loaded (e.g. an extra not installed)


def plants() -> list[PlantInfo]:
    """Every plant type that can be looked up, loaded to read its spec (one that fails to
    load is listed with the reason)."""
    from mbi_cli.core import registry
    from mbi_cli.errors import MbiError

    eps = registry._entry_points()
    out = []
    for name in registry.available():
        if name in registry.BUILTIN:
            origin = f"built in ({registry.BUILTIN[name].partition(':')[0]})"
        elif name in eps:
            ep = eps[name]
            dist = getattr(getattr(ep, "dist", None), "name", None)
            origin = f"entry point ({ep.value}" + (f", {dist})" if dist else ")")
        else:
            origin = "registered in this process"
        try:
            spec = registry.get(name)
        except MbiError as exc:
            out.append(PlantInfo(name, origin, "", (), (), str(exc)))
            continue
        if origin.startswith("registered"):
            origin = f"registered by {spec.make_plant.__module__}"
        system = dict(spec.defaults.get("system") or {})
        out.append(
            PlantInfo(
                name,
                origin,
                spec.description,
                tuple(system.get("state_names") or ()),
                tuple(system.get("input_names") or ()),
            )  # fmt: skip
        )
    return out


@dataclass(frozen=True)
class ConfigKey:
    """One key of a config: dotted name, what it accepts, default, unit, a line of doc."""

    name: str
    type: str
    default: Any
    unit: str
    doc: str

    def as_dict(self) -> dict[str, Any]:
        """JSON-able: the default as plain YAML data."""
        from mbi_cli.schema import to_plain

        return {
            "name": self.name, "type": self.type, "default": to_plain(self.default),
            "unit": self.unit, "doc": self.doc,
        }  # fmt: skip


class _Probe:
    """A value no checker accepts: its message then says what it expects."""

    def __repr__(self) -> str:
        return "<probe>"


def _accepts(check: Any, annotation: Any) -> str:
    """What a checker accepts, in its own words ("a number in (0, 1]", "true or false")."""
    from mbi_cli.schema import Invalid

    try:
        check(_Probe())
    except Invalid as exc:
        text = str(exc)
        text = re.sub(r",? ?got <probe>", "", text)
        text = re.sub(r"^item \d+: ", "", text)
        if text.startswith("expected "):
            text = text[len("expected ") :]
        return " ".join(text.split())
    except Exception:  # noqa: BLE001 - a plant's own checker may fail otherwise; fall back
        pass
    return str(annotation).replace("typing.", "")


#: An ``Attributes`` entry's type that says only the type ("int", "tuple of str, ...").
_TYPE_ONLY = re.compile(
    r"^(int|float|bool|str|tuple|list|dict|mapping|callable|None|\"|\{|[A-Z]\w*Config\b)"
)


def _first_sentence(text: str) -> str:
    """Up to the first full stop that ends a sentence (not "e.g.", not inside brackets)."""
    depth = 0
    for i, ch in enumerate(text):
        if ch in "([{":
            depth += 1
        elif ch in ")]}":
            depth = max(0, depth - 1)
        elif ch == "." and depth == 0 and (i + 1 == len(text) or text[i + 1] == " "):
            if not re.search(r"(e\.g|i\.e|cf|etc|vs)$", text[:i]):
                return text[: i + 1]
    return text


_DOC_ENTRY = re.compile(r"^([A-Za-z_][\w]*(?:\s*,\s*[A-Za-z_][\w]*)*)\s*:\s*(.*)$")


def _docs(cls: type) -> dict[str, str]:
    """name -> one line for the fields of a schema class: its ``Attributes`` docstring, its
    bases' (a plant's teacher section extends the core one), and that of the class its
    ``__mbi_convert__`` builds (e.g. a simulator's parameters), the class's own first."""
    out: dict[str, str] = {}
    sources = [c for c in reversed(cls.__mro__) if c is not object]
    convert = getattr(cls, "__mbi_convert__", None)
    if convert is not None:
        try:
            sources.insert(len(sources) - 1, type(convert({})))
        except Exception:  # noqa: BLE001 - a section whose defaults do not build alone
            pass
    for c in sources:
        for name, line in _class_docs(c).items():
            if line and not line.startswith("see "):
                out[name] = line
    return out


def _plain_text(text: str) -> str:
    """Docstring markup out: ``x`` -> x, :class:`~a.B` -> B."""
    text = re.sub(r":\w+:`~?(?:[\w.]*\.)?([^`]+)`", r"\1", text)
    return text.replace("``", "")


def _class_docs(cls: type) -> dict[str, str]:
    """name -> one line, from the class docstring's ``Attributes`` section (numpy style)."""
    doc = inspect.cleandoc(cls.__doc__ or "")
    lines = doc.splitlines()
    try:
        start = next(i for i, ln in enumerate(lines) if ln.strip() == "Attributes")
    except StopIteration:
        return {}
    out: dict[str, str] = {}
    names: list[str] = []
    kind = ""
    body: list[str] = []

    def flush() -> None:
        if kind.startswith("see "):  # documented where it is defined (a base class)
            return
        text = " ".join(body).strip()
        if not text and not _TYPE_ONLY.match(kind):  # "offsets : 7 numbers: value = ..."
            text = kind
        for n in names:
            out[n] = _first_sentence(_plain_text(text))

    for ln in lines[start + 2 :]:
        if not ln.strip():
            continue
        if not ln.startswith(" "):
            m = _DOC_ENTRY.match(ln)
            if m is None:  # the next section ("Notes", ...)
                break
            flush()
            names = [n.strip() for n in m.group(1).split(",")]
            kind, body = m.group(2).strip(), []
        else:
            body.append(ln.strip())
    flush()
    return out


_UNIT_SUFFIX = {"_s": "s", "_m": "m", "_rad": "rad", "_hz": "Hz", "_v": "V", "_n": "N"}
_UNIT_IN_DOC = re.compile(
    r", (kg m\^2|N m s/rad|N m/A|N m|m/s\^2|rad/s\^2|rad/s|m/s|ohm|rad|mm|ms|kg|Hz|s|m|N|V|A)"
    r"(?=[,.;)]| \()"
)


def _unit(name: str, doc: str) -> str:
    if name == "Ts":
        return "s"
    for suffix, unit in _UNIT_SUFFIX.items():
        if name.lower().endswith(suffix):
            return unit
    m = _UNIT_IN_DOC.search(doc + ".")
    return m.group(1) if m else ""


def _walk(cls: type, prefix: str, defaults: Mapping | None, sections: Mapping) -> Iterator:
    docs = _docs(cls)
    for f in dataclasses.fields(cls):
        if f.name == "source":
            continue
        name = f"{prefix}{f.name}"
        given = defaults.get(f.name, dataclasses.MISSING) if isinstance(defaults, Mapping) else (
            dataclasses.MISSING
        )  # fmt: skip
        if "section" in f.metadata:
            sub = sections.get(name, f.metadata["section"])
            if sub is object or not dataclasses.is_dataclass(sub):
                continue
            yield from _walk(sub, f"{name}.", given if isinstance(given, Mapping) else None,
                             sections)  # fmt: skip
            continue
        if "check" not in f.metadata:
            continue
        default = f.default if given is dataclasses.MISSING else given
        if default is dataclasses.MISSING and f.default_factory is not dataclasses.MISSING:
            default = f.default_factory()
        doc = docs.get(f.name, "")
        yield ConfigKey(name, _accepts(f.metadata["check"], f.type), default,
                        _unit(f.name, doc), doc)  # fmt: skip


def config_keys(plant: str | None = None) -> list[ConfigKey]:
    """Every key of a config of plant type ``plant`` (default: the default plant), in the
    order of the schema, with the plant's defaults where it gives them.

    Raises
    ------
    ConfigError
        No such plant type, or its module cannot be loaded.
    """
    from mbi_cli.config import Config, TeacherConfig
    from mbi_cli.core import registry

    spec = registry.get(plant or registry.DEFAULT_PLANT)
    sections = {"plant": spec.section, "teacher": spec.teacher_section or TeacherConfig}
    defaults = dict(spec.defaults)  # the plant's own defaults (edro: sensor.velocity)
    keys = list(_walk(Config, "", defaults, sections))
    plant_type = ConfigKey(
        "plant.type", "a plant type (mbi plants lists them)", spec.name, "",
        "The kind of plant; the keys of plant and teacher below are its own.",
    )  # fmt: skip
    return [plant_type if k.name == "plant.type" else k for k in keys]


def format_default(value: Any, width: int = 40) -> str:
    """A default as YAML would write it, on one line (cut with ... past ``width``)."""
    from mbi_cli.schema import to_plain

    plain = to_plain(value)
    if isinstance(plain, str):
        text = plain if plain.strip() and plain == plain.strip() else json.dumps(plain)
    else:
        text = json.dumps(plain, separators=(", ", ": "))
    return text if len(text) <= width else text[: width - 3] + "..."


def _fill(text: str, width: int, indent: str = "", more: str = "    ") -> list[str]:
    import textwrap

    return textwrap.wrap(text, width=width, initial_indent=indent, subsequent_indent=more,
                         break_on_hyphens=False) or [indent]  # fmt: skip


def format_keys(keys: list[ConfigKey], width: int = 80) -> list[str]:
    """Lines for a terminal of ``width`` columns: per key its name, default and unit, then
    what it accepts and its line of documentation, indented."""
    lines = []
    for k in keys:
        default = format_default(k.default, 2 * width)
        lines += _fill(f"{k.name} = {default}" + (f"  [{k.unit}]" if k.unit else ""), width,
                       more="        ")  # fmt: skip
        lines += _fill(k.type, width, "    ", "      ")
        if k.doc:
            lines += _fill(k.doc, width, "    ", "    ")
    return lines


def format_plants(rows: list[PlantInfo], width: int = 80) -> list[str]:
    """Lines for ``mbi plants``: name and origin, description, state and input names."""
    lines = []
    for p in rows:
        lines += _fill(f"{p.name}: {p.origin}", width)
        if p.error:
            lines += _fill(f"cannot be loaded: {p.error}", width, "    ", "    ")
            continue
        if p.description:
            lines += _fill(p.description, width, "    ", "    ")
        if p.state_names:
            io = f"states: {', '.join(p.state_names)}; inputs: {', '.join(p.input_names)}"
        else:
            io = "states and inputs: from the config (system.state_names, ...)"
        lines += _fill(io, width, "    ", "    ")
    return lines


def config_summary(yaml_text: str) -> str:
    """The first sentence of a config file's leading comment (what ``mbi configs`` shows)."""
    para = []
    for line in yaml_text.splitlines():
        if not line.startswith("#"):
            break
        text = line[1:].strip()
        if not text:
            break
        para.append(text)
    return _first_sentence(" ".join(para))
