"""Every generated block of the docs is what its command writes today: the pipeline figure from
dvc.yaml, each results table from the snapshot it names. A table typed by hand, or one whose
command or data changed, fails here."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
from docblocks import add_entry, block, block_command, blocks, write_block  # noqa: E402

DOCS = ["README.md", "docs/results.md", "docs/experiments.md"]
GENERATED = [(doc, name) for doc in DOCS if (ROOT / doc).is_file() for name in blocks((ROOT / doc).read_text())]


def test_the_docs_have_generated_blocks():
    assert ("README.md", "pipeline") in GENERATED and any(doc == "docs/results.md" for doc, _ in GENERATED)


@pytest.mark.parametrize("doc, name", GENERATED)
def test_a_generated_block_is_what_its_command_writes(doc, name, tmp_path):
    original = blocks((ROOT / doc).read_text())[name]
    command = block_command(original)
    assert command[:2] == ["python", "scripts/" + Path(command[1]).name] and "--write" in command, command
    assert command[command.index("--write") + 1] == doc, f"{doc}: block {name} writes another file"
    copy = tmp_path / Path(doc).name
    shutil.copy(ROOT / doc, copy)
    command[command.index("--write") + 1] = str(copy)
    run = subprocess.run([sys.executable, *command[1:]], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    written = blocks(copy.read_text())[name].replace(f"--write {copy}", f"--write {doc}", 1)
    assert written == original, f"{doc}: block {name} is not what its command writes"


def test_block_round_trip(tmp_path):
    page = tmp_path / "p.md"
    page.write_text("a\n<!-- BEGIN generated:x -->\n<!-- END generated:x -->\nb\n")
    write_block(page, "x", ["python", "scripts/t.py", "--write", "p.md"], "| t |")
    assert page.read_text() == "a\n" + block("x", ["python", "scripts/t.py", "--write", "p.md"], "| t |") + "\nb\n"
    assert block_command(blocks(page.read_text())["x"]) == ["python", "scripts/t.py", "--write", "p.md"]


def test_a_snapshot_replaces_its_own_seeds_entry_and_keeps_the_others(tmp_path):
    into = tmp_path / "entries.json"
    add_entry(into, "pave", {"seed": 0, "success": 0.1})
    add_entry(into, "pave", {"seed": 1, "success": 0.2})
    add_entry(into, "pave", {"seed": 0, "success": 0.3})
    assert json.loads(into.read_text()) == {"pave@s0": {"seed": 0, "success": 0.3},
                                            "pave@s1": {"seed": 1, "success": 0.2}}


def test_the_readme_stays_a_users_page_of_at_most_300_lines():
    """Experiment records belong in docs/; the README keeps to running, configuring and extending."""
    assert len((ROOT / "README.md").read_text().splitlines()) <= 300
