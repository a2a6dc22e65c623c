"""The Markdown report every study script here writes: its title, how to rerun it, its table."""

from __future__ import annotations

from pathlib import Path


def preamble(title: str, script: str, doc: str) -> list[str]:
    """Title and the rerun line: `python benchmarks/<script>`: the docstring's third paragraph (what it runs)."""
    return [f"# {title}", "", f"`python benchmarks/{Path(script).name}`: " + " ".join(doc.split("\n\n")[2].split()), ""]


def publish(out: Path, lines: list[str]) -> int:
    """Write the report to ``out``, print it, and return the script's exit status (0)."""
    text = "\n".join(lines) + "\n"
    out.write_text(text)
    print(text)
    return 0
