r"""MkDocs hooks: the README is the site's home page, and pages still being written are tolerated.

The README links to the pages as ``docs/NAME.md`` (right on GitHub); on the site
it is ``index.md`` beside them, so those links lose their ``docs/`` prefix here.
A page named in the nav that does not exist yet gets a one-line stand-in instead
of failing the strict build. GitHub wants a pipe in a table cell's code escaped
(``a \| b``); Python-Markdown would show the backslash, so it goes on the site.
The API page's docstrings cross-reference as Sphinx does (``:class:`Behavior```);
the roles go, the names stay code.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from mkdocs.structure.files import File, Files

ROOT = Path(__file__).resolve().parent.parent
CODE = re.compile(r"`[^`]*`")
ROLE = re.compile(r":(?:py:)?(?:class|func|meth|mod|data|attr|exc|obj):(?=<code>)")
#: Pages other engineers are writing; until they exist, each is a stand-in.
COMING = {
    "operations.md": "Live operations",
    "console.md": "The operator's console",
}


def readme_for_site(text: str) -> str:
    """The README with its links into docs/ made relative to the site's home."""
    return re.sub(r"\]\(docs/([^)]*)\)", r"](\1)", text)


def on_page_markdown(markdown: str, **_: Any) -> str:
    """Table rows' code spans without GitHub's escaped pipes."""
    return "\n".join(
        CODE.sub(lambda m: m.group(0).replace("\\|", "|"), line) if line.startswith("|") else line
        for line in markdown.split("\n")
    )


def on_page_content(html: str, **_: Any) -> str:
    """Docstrings' Sphinx roles left out of the rendered API reference."""
    return ROLE.sub("", html)


def on_files(files: Files, config: Any) -> Files:
    """Add the README as index.md, and a stand-in for each missing page of COMING."""
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    files.append(File.generated(config, "index.md", content=readme_for_site(readme)))
    for name, title in COMING.items():
        if files.get_file_from_path(name) is None:
            text = f"# {title}\n\nThis page is being written.\n"
            files.append(File.generated(config, name, content=text))
    return files
