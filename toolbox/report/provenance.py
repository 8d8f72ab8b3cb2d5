"""Provenance of a report: the project's version control state, the software versions,
and the data READMEs with a list of the data files and their SHA-256.
"""
from __future__ import annotations

import hashlib
import platform
import subprocess
from pathlib import Path
from typing import List, Optional, Tuple

import pandas as pd

from toolbox.report.document import frame_to_markdown
from toolbox.report.markup import shift_headings

#: files read for the data provenance section, relative to the project root
PROVENANCE_FILES: Tuple[str, ...] = ("data/README.md", "data/README_macro.md")



def project_root() -> Path:
    """The folder holding ``toolbox/`` (and ``data/`` in a source checkout)."""
    return Path(__file__).resolve().parents[2]


def git_commit(root: Path) -> str:
    """The short commit of the checkout at ``root`` (", with uncommitted changes" when
    tracked files differ from it); empty outside a git checkout."""
    if not (root / ".git").exists():
        return ""
    try:
        res = subprocess.run(["git", "-C", str(root), "rev-parse", "--short", "HEAD"],
                             capture_output=True, text=True, timeout=5)
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=5)
    except (OSError, subprocess.SubprocessError):
        return ""
    if res.returncode != 0:
        return ""
    return res.stdout.strip() + (", with uncommitted changes" if dirty.stdout.strip() else "")


def software_versions() -> str:
    """Python's version and those of the main libraries, on one line."""
    from importlib import metadata

    parts = [f"Python {platform.python_version()}"]
    for dist in ("casadi", "numpy", "scipy", "pandas", "matplotlib", "control"):
        try:
            parts.append(f"{dist} {metadata.version(dist)}")
        except metadata.PackageNotFoundError:
            continue
    return ", ".join(parts)


def provenance_markdown(root: Optional[Path] = None) -> str:
    """The data provenance section's body: the data READMEs and a list of the data
    files with their size and SHA-256."""
    root = project_root() if root is None else Path(root)
    parts: List[str] = []
    found = False
    for rel in PROVENANCE_FILES:
        path = root / rel
        if path.is_file():
            found = True
            parts.append(f"### From `{rel}`\n")
            parts.append(shift_headings(path.read_text(encoding="utf-8", errors="replace"), 4))
            parts.append("")
    if not found:
        parts.append("No data description was found (looked for "
                     + ", ".join(f"`{r}`" for r in PROVENANCE_FILES) + f" under `{root}`).")
        parts.append("")
    data_dir = root / "data"
    files = sorted(p for p in data_dir.rglob("*") if p.is_file() and not p.name.startswith(".")) \
        if data_dir.is_dir() else []
    if files:
        rows = []
        for p in files:
            h = hashlib.sha256()
            with open(p, "rb") as fh:
                for chunk in iter(lambda: fh.read(1 << 20), b""):
                    h.update(chunk)
            rows.append({"file": p.relative_to(root).as_posix(), "bytes": p.stat().st_size,
                         "sha256 (first 16)": h.hexdigest()[:16]})
        parts.append("### Data files\n")
        parts.append(frame_to_markdown(pd.DataFrame(rows)))
    return "\n".join(parts).strip() + "\n"



__all__ = ["PROVENANCE_FILES", "project_root", "git_commit", "software_versions",
           "provenance_markdown"]
