"""Shared by the benchmark scripts: every figure a benchmark measures goes to one JSON file (the
figures the docs cite are read from there), and is echoed so a run in a terminal shows it too."""

from __future__ import annotations

import json
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path


def package_versions(*packages: str) -> dict[str, str | None]:
    """Installed versions of the packages a benchmark's figures depend on (None: not installed)."""
    out: dict[str, str | None] = {}
    for package in packages:
        try:
            out[package] = version(package)
        except PackageNotFoundError:
            out[package] = None
    return out


def write_results(path: Path, results: dict) -> None:
    """Write ``results`` to ``path`` as indented JSON (creating its folder) and print it."""
    text = json.dumps(results, indent=2) + "\n"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    print(text, end="")
    print(f"wrote {path}")
