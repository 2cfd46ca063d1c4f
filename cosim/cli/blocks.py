"""``cosim blocks [TYPE]``: the block types a diagram file can name, and one type's
ports and parameters, from the blocks' own declarations.

Without TYPE: every type (the standard ones, every installed ``cosim.blocks`` entry
point's, every ``--plugin``'s) with the first line of its docstring. With TYPE: where it
comes from; its ports as a block built with the default parameters declares them
(direction, width, unit, feedthrough and the inputs it depends on; "inherited" where the
connection decides), or, when the type has required parameters, its docstring's ports
table; and its parameters (:func:`cosim.blocks.registry.parameters_of_type`: the
constructor's keyword-only arguments) with their defaults and the docstring's description
of each (which gives the unit).
"""

from __future__ import annotations

import argparse
import inspect
import re
from typing import Any

from cosim.cli._args import add_plugin_argument
from cosim.errors import CosimError

_EPILOG = """examples:
  cosim blocks                       every block type
  cosim blocks PID                   its ports and parameters
  cosim blocks --plugin myblocks.py  the types of a plugin too
"""


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "blocks",
        help="list the block types, or show one type's ports and parameters",
        description="List every block type a diagram file can name (standard, installed "
        "entry points of the group 'cosim.blocks', --plugin modules), or show one type's "
        "ports (width, unit, feedthrough) and parameters (defaults, units).",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("type", nargs="?", metavar="TYPE", help="a block type, e.g. PID")
    add_plugin_argument(p)
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from cosim.blocks.registry import all_block_types, block_type

    if args.type is None:
        types = all_block_types()
        print(_listing(types))
        return 0
    block_type(args.type)  # an unknown type: the registry's one-line error
    print(describe_type(args.type))
    return 0


def _summary(cls: type) -> str:
    doc = inspect.getdoc(cls) or ""
    return doc.split("\n\n", 1)[0].replace("\n", " ").strip()


def _listing(types: dict[str, type]) -> str:
    from cosim.blocks.registry import type_source

    width = max(len(n) for n in types)
    rows = []
    for name, cls in types.items():
        source = type_source(name)
        where = "" if source == "cosim" else f"  [{source}]"
        rows.append(f"{name:<{width}}  {_summary(cls)}{where}")
    return "\n".join(rows)


def describe_type(name: str) -> str:
    """The text of ``cosim blocks NAME``."""
    from cosim.blocks.registry import REQUIRED, block_type, parameters_of_type, type_source

    cls = block_type(name)
    params = parameters_of_type(cls)
    lines = [f"{name}  ({type_source(name)}: {cls.__module__}.{cls.__qualname__})"]
    lines.append(f"  {_summary(cls)}")
    lines.append("")
    lines += _ports(cls, name, [p for p, d in params.items() if d is REQUIRED])
    lines.append("")
    lines.append("parameters (default; description):")
    described = _parameter_docs(cls)
    pwidth = max((len(p) for p in params), default=0)
    for p, default in params.items():
        shown = "required" if default is REQUIRED else repr(default)
        lines.append(f"  {p:<{pwidth}}  {shown:<12}  {described.get(p, '')}".rstrip())
    return "\n".join(lines)


def _ports(cls: type, name: str, required: list[str]) -> list[str]:
    if required:
        table = _docstring_ports(cls)
        head = (
            f"ports (they depend on the parameters: {', '.join(required)} "
            "required); the docstring's table:"
        )
        return [head, *(f"  {row}" for row in table)] if table else [head, "  (none listed)"]
    try:
        block: Any = cls("example")
    except CosimError as exc:
        table = _docstring_ports(cls)
        return [f"ports (the defaults do not build one: {exc}); the docstring's table:",
                *(f"  {row}" for row in table)]  # fmt: skip
    ports = [*block.in_ports.values(), *block.out_ports.values()]
    if not ports:
        return ["ports: none"]
    rows = [("port", "direction", "width", "unit", "feedthrough")]
    for port in ports:
        width = str(port.width) if port.width is not None else "inherited"
        unit = port.unit or ("inherited" if port.inherit_unit else "-")
        if port.direction == "in":
            through = ""
        elif not port.feedthrough:
            through = "no (state)"
        else:
            through = "from " + (", ".join(port.depends) if port.depends else "every input")
        rows.append((port.name, port.direction, width, unit, through))
    widths = [max(len(r[i]) for r in rows) for i in range(5)]
    out = ["ports (as declared with the default parameters):"]
    for r in rows:
        out.append("  " + "  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip())
    return out


def _docstring_ports(cls: type) -> list[str]:
    """The rows of the docstring's ``port direction width unit`` table."""
    doc = inspect.getdoc(cls) or ""
    lines = doc.splitlines()
    for i, line in enumerate(lines):
        if re.match(r"^\s*port\s+direction\s+width\s+unit\s*$", line):
            rows = [line.strip()]
            for row in lines[i + 1 :]:
                if re.match(r"^\s*=+(\s+=+)*\s*$", row):
                    if len(rows) > 1:
                        break
                    continue
                if not row.strip():
                    break
                rows.append(row.strip())
            return rows
    return []


def _parameter_docs(cls: type) -> dict[str, str]:
    """``{name: description}`` from the numpydoc Parameters section of the class docstring:
    the first line of each entry's text; an entry naming several parameters whose text
    lists as many comma-separated items (``N, Jm [kg m²], ...``) gives each its own."""
    doc = inspect.getdoc(cls) or ""
    match = re.search(r"^Parameters\n-+\n(.*?)(?:\n\n[A-Z][^\n]*\n-+\n|\Z)", doc, re.S | re.M)
    if not match:
        return {}
    entries: list[tuple[list[str], list[str]]] = []
    pending = ""
    for line in match.group(1).splitlines():
        if line and not line.startswith(" "):
            text = pending + line.rstrip("\\").strip()
            if line.endswith("\\"):
                pending = text + " "
                continue
            pending = ""
            entries.append(([n.strip() for n in text.split(",") if n.strip()], []))
        elif line.strip() and entries:
            entries[-1][1].append(line.strip())
    out: dict[str, str] = {}
    for names, body in entries:
        if not body:
            continue
        items = _top_level_items(" ".join(body))
        for i, n in enumerate(names):
            if len(names) > 1 and len(items) >= len(names):
                out[n] = items[i].split(": ", 1)[0] if i == len(names) - 1 else items[i]
            else:
                out[n] = body[0]
    return out


def _top_level_items(text: str) -> list[str]:
    """``text`` split at the commas outside brackets and parentheses."""
    items, depth, current = [], 0, ""
    for c in text:
        depth += c in "([{"
        depth -= c in ")]}"
        if c == "," and depth == 0:
            items.append(current.strip())
            current = ""
        else:
            current += c
    items.append(current.strip())
    return items
