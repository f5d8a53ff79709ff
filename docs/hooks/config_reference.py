"""mkdocs hook: the configuration reference, generated from ``ppo_cli/config.py`` at build time.

The page ``configuration.md`` holds the marker ``<!-- config-reference -->``; this hook replaces
it with one table per section of :class:`ppo_cli.config.TrainConfig`: every key, its type, its
default and the comment written above the field in the source. A key with no comment of its
own (``huber_delta`` below ``value_loss``) shares the comment of the field above it. Only
``ppo_cli.config`` is imported (for the defaults and the allowed values); the comments are read
from the source with :mod:`ast` and :mod:`tokenize`, so the page cannot drift from the code.
"""

from __future__ import annotations

import ast
import dataclasses
import io
import sys
import tokenize
from pathlib import Path
from typing import Any

MARKER = "<!-- config-reference -->"
ROOT = Path(__file__).resolve().parents[2]
SOURCE = ROOT / "ppo_cli" / "config.py"


def _comments(source: str) -> dict[int, str]:
    """Line number -> the text of a comment that is alone on its line."""
    out = {}
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type == tokenize.COMMENT and not tok.line[: tok.start[1]].strip():
            out[tok.start[0]] = tok.string.lstrip("#").strip()
    return out


def field_docs(source: str) -> dict[str, list[tuple[str, str, str]]]:
    """Per dataclass name: (field, annotation, comment) in source order."""
    comments = _comments(source)
    tree = ast.parse(source)
    out: dict[str, list[tuple[str, str, str]]] = {}
    for node in tree.body:
        if not isinstance(node, ast.ClassDef):
            continue
        rows: list[tuple[str, str, str]] = []
        for stmt in node.body:
            if not (isinstance(stmt, ast.AnnAssign) and isinstance(stmt.target, ast.Name)):
                continue
            lines, line = [], stmt.lineno - 1
            while line in comments:
                lines.insert(0, comments[line])
                line -= 1
            text = " ".join(lines)
            if not text and rows and rows[-1][2]:
                text = rows[-1][2]  # shares the comment of the field above it
            rows.append((stmt.target.id, ast.unparse(stmt.annotation), text))
        if rows:
            out[node.name] = rows
    return out


def _render(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, dict):
        return "{}" if not value else str(value)
    if isinstance(value, list):
        return "[" + ",".join(_render(v) for v in value) + "]"
    return str(value)


def _cell(text: str) -> str:
    """A table cell's text: a pipe outside a code span escaped (Python-Markdown's tables keep
    the pipes inside backticks as they are, and would show an escape there)."""
    pieces = text.split("`")
    return "`".join(p if i % 2 else p.replace("|", "\\|") for i, p in enumerate(pieces))


def reference() -> str:
    """The Markdown tables, one per section of TrainConfig."""
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    from ppo_cli import config

    docs = field_docs(SOURCE.read_text())
    defaults = config.TrainConfig()
    sections: list[tuple[str, type, Any]] = [("", config.TrainConfig, defaults)]
    for f in dataclasses.fields(config.TrainConfig):
        value = getattr(defaults, f.name)
        if dataclasses.is_dataclass(value):
            sections.append((f.name, type(value), value))
    parts = []
    for prefix, cls, obj in sections:
        title = f"`{prefix}`" if prefix else "Top level"
        parts += [f"### {title}", ""]
        doc = (cls.__doc__ or "").strip()
        if prefix and doc and not doc.startswith(f"{cls.__name__}("):
            parts += [" ".join(doc.split()), ""]
        parts += ["| key | type | default | meaning |", "|---|---|---|---|"]
        for name, annotation, comment in docs[cls.__name__]:
            value = getattr(obj, name)
            if dataclasses.is_dataclass(value):
                continue  # a section: its own table
            key = f"{prefix}.{name}" if prefix else name
            meaning = comment or "-"
            allowed = config.CHOICES.get(key)
            if allowed:
                meaning += f" (one of: {config.choices(allowed)})"
            if key in config.POSITIVE:
                meaning += " (must be positive)"
            parts.append(f"| `{key}` | `{annotation}` | `{_render(value)}` | {_cell(meaning)} |")
        parts.append("")
    return "\n".join(parts)


def on_page_markdown(markdown: str, page: Any, config: Any, files: Any) -> str:
    if MARKER in markdown:
        return markdown.replace(MARKER, reference())
    return markdown
