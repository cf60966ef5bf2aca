"""MkDocs hook: the repository files the pages link to, in the site.

The pages link to files outside ``docs/`` by their path in the repository (``../notebooks/05_your_robot.ipynb``,
``../CHANGELOG.md``, ``../examples/mujoco_loop.py``), so each page also reads on its own in the repository. At
build time this hook puts those files in the site and points the links at them:

- every notebook becomes a page, ``notebooks/<name>.md``: its Markdown cells as they are and its code cells as
  Python blocks (the notebooks are committed without outputs; nothing is executed here);
- ``CHANGELOG.md`` becomes the page ``changelog.md``;
- any other linked file is copied as it is under ``repository/<its path>``.

A link to a file that does not exist is left alone, so ``mkdocs build --strict`` fails on it as on any broken link.
"""

from __future__ import annotations

import json
import posixpath
import re
from pathlib import Path
from typing import Any

from mkdocs.structure.files import File, Files

#: a Markdown link or image target: ](target) or ](target#anchor), not inside a code span
_LINK = re.compile(r"(\]\()([^)\s#]+)(#[^)\s]*)?(\))")
_FENCE = re.compile(r"^(```|~~~)")

_site: dict[Path, str] = {}  # a repository file -> its place in the site (src_uri)


def _root(config: Any) -> Path:
    return Path(config["config_file_path"]).resolve().parent


def notebook_markdown(path: Path, root: Path) -> str:
    """A notebook as a Markdown page: the Markdown cells as they are, the code cells as Python blocks."""
    cells = json.loads(path.read_text(encoding="utf-8"))["cells"]
    rel = path.relative_to(root).as_posix()
    parts = []
    for i, cell in enumerate(cells):
        source = "".join(cell["source"]).rstrip()
        if cell["cell_type"] == "markdown":
            parts.append(source)
            if i == 0:  # after the title
                parts.append(
                    f'!!! note "`{rel}`"\n    This page is the notebook as committed, without outputs. Run it '
                    f"with `pip install jupyterlab` and `jupyter lab {rel}` from the repository root (the test "
                    "suite executes every notebook headless, `tests/test_notebooks.py`)."
                )
        elif cell["cell_type"] == "code" and source:
            parts.append(f"```python\n{source}\n```")
    return "\n\n".join(parts) + "\n"


def _outside(src_uri: str, target: str, docs: Path, root: Path) -> Path | None:
    """The repository file a page's relative link points to, when it lies outside ``docs/``."""
    if "://" in target or target.startswith(("/", "mailto:")):
        return None
    path = (docs / posixpath.dirname(src_uri) / target).resolve()
    try:
        path.relative_to(docs)
        return None
    except ValueError:
        pass
    try:
        path.relative_to(root)
    except ValueError:
        return None
    return path if path.is_file() else None


def _links(markdown: str):
    """(match) of every link target outside fenced code blocks."""
    fenced = False
    for line in markdown.splitlines():
        if _FENCE.match(line.lstrip()):
            fenced = not fenced
            continue
        if not fenced:
            yield from _LINK.finditer(re.sub(r"`[^`]*`", "", line))


def on_files(files: Files, config: Any) -> Files:
    root, docs = _root(config), Path(config["docs_dir"]).resolve()
    _site.clear()
    for notebook in sorted((root / "notebooks").glob("*.ipynb")):
        uri = f"notebooks/{notebook.stem}.md"
        files.append(File.generated(config, uri, content=notebook_markdown(notebook, root)))
        _site[notebook] = uri
    changelog = root / "CHANGELOG.md"
    files.append(File.generated(config, "changelog.md", content=changelog.read_text(encoding="utf-8")))
    _site[changelog] = "changelog.md"
    for page in list(files.documentation_pages()):
        if page.abs_src_path is None:
            continue
        for match in _links(Path(page.abs_src_path).read_text(encoding="utf-8")):
            path = _outside(page.src_uri, match.group(2), docs, root)
            if path is not None and path not in _site:
                uri = "repository/" + path.relative_to(root).as_posix()
                files.append(File.generated(config, uri, abs_src_path=str(path)))
                _site[path] = uri
    return files


def on_page_markdown(markdown: str, page: Any, config: Any, files: Files) -> str:
    root, docs = _root(config), Path(config["docs_dir"]).resolve()

    def point(match: re.Match) -> str:
        path = _outside(page.file.src_uri, match.group(2), docs, root)
        if path is None or path not in _site:
            return match.group(0)
        target = posixpath.relpath(_site[path], posixpath.dirname(page.file.src_uri) or ".")
        return f"{match.group(1)}{target}{match.group(3) or ''}{match.group(4)}"

    out, fenced = [], False
    for line in markdown.splitlines(keepends=True):
        if _FENCE.match(line.lstrip()):
            fenced = not fenced
        elif not fenced:
            spans = re.split(r"(`[^`]*`)", line)  # not inside code spans
            line = "".join(s if s.startswith("`") else _LINK.sub(point, s) for s in spans)
        out.append(line)
    return "".join(out)
