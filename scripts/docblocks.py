"""Generated blocks of the docs: a table between two markers, under the command that wrote it.

    <!-- BEGIN generated:NAME -->
    `python scripts/ablations.py tabulate ... --write docs/results.md --block NAME`

    | table ... |
    <!-- END generated:NAME -->

The command writes the whole block, itself included, so `tests/test_docs.py` can rerun every
block's command and fail when a table no longer matches what its command writes.
"""

from __future__ import annotations

import json
import re
import shlex
from pathlib import Path

from pave_core.artifacts import write_bytes_atomic

_BLOCK = re.compile(r"<!-- BEGIN generated:(?P<name>[\w.-]+) -->\n(?P<body>.*?)<!-- END generated:(?P=name) -->",
                    re.DOTALL)


def block(name: str, command: list[str], body: str) -> str:
    return (f"<!-- BEGIN generated:{name} -->\n`{shlex.join(command)}`\n\n{body.rstrip()}\n"
            f"<!-- END generated:{name} -->")


def blocks(text: str) -> dict[str, str]:
    """name -> the whole block, markers included."""
    return {m["name"]: m[0] for m in _BLOCK.finditer(text)}


def block_command(whole: str) -> list[str]:
    """The command a block says wrote it (its first line after the marker)."""
    return shlex.split(whole.splitlines()[1].strip("`"))


def write_block(path: Path, name: str, command: list[str], body: str) -> None:
    """Replace block ``name`` of ``path``; a block the file does not have yet is refused, so a
    typo in --block cannot append a stray table: add the two marker lines where it belongs first."""
    text = path.read_text()
    found = blocks(text)
    if name not in found:
        raise SystemExit(f"error: {path}: no block {name!r} (add '<!-- BEGIN generated:{name} -->' and "
                         f"'<!-- END generated:{name} -->' where it belongs; found: {', '.join(found) or 'none'})")
    path.write_text(text.replace(found[name], block(name, command, body)))


def add_entry(into: Path, name: str, entry: dict) -> None:
    """Add a run's snapshot to the JSON file of entries a block is written from, keyed by its name
    and seed (``NAME@sSEED``) so a rerun of the same seed replaces its entry and seeds pool by name."""
    entries = json.loads(into.read_text()) if into.is_file() else {}
    entries[f"{name}@s{entry['seed']}"] = entry
    write_bytes_atomic(into, (json.dumps(entries, indent=1, sort_keys=True) + "\n").encode())
