"""MkDocs hooks of the documentation site (mkdocs.yml: ``hooks``).

* ``changelog.md`` is generated from the repository's CHANGELOG.md (one copy of the text).
* The API reference shows the docstrings' Sphinx roles (``:func:`simulate```,
  ``:class:`~robustmbs.errors.InputError```) as the code they name, as Sphinx would
  (``~``: the last name only), and ``:math:`` as its TeX source in code (the site loads no
  script from the network); the docstrings keep numpydoc's roles for other tools. A role
  left over in a page (a form this hook does not know) is a build warning.
* The Python code blocks of the tutorials run while the site builds, in one namespace per
  page and in a temporary working directory, and their printed output is shown under each
  block: a tutorial that no longer runs fails the build (``mkdocs build --strict``), so the
  tutorials cannot rot. A block fenced as ```` ```python norun ```` is shown, not run.
"""

from __future__ import annotations

import contextlib
import io
import logging
import os
import re
import tempfile
from pathlib import Path

from mkdocs.exceptions import PluginError
from mkdocs.structure.files import File

ROOT = Path(__file__).resolve().parent
log = logging.getLogger("mkdocs.plugins.robustmbs")
_BLOCK = re.compile(r"^```python[ \t]*\n(.*?)^```[ \t]*$", re.S | re.M)


#: A Sphinx role around inline code, as Markdown renders ``:func:`name```.
_ROLE = re.compile(r":(?:py:)?(?:func|class|meth|attr|mod|data|obj|exc|const|term|math):<code>(~?)([^<]*)</code>")
_LEFT = re.compile(r":(?:py:)?(?:func|class|meth|attr|mod|data|obj|exc|const|term|math):(?=<code>|`)")


def on_page_content(html, page, config, files):
    def code(m: re.Match) -> str:
        name = m.group(2)
        return f"<code>{name.rsplit('.', 1)[-1] if m.group(1) else name}</code>"

    html = _ROLE.sub(code, html)
    left = _LEFT.search(html)
    if left is not None:
        log.warning("%s: a Sphinx role the API reference does not render: %r", page.file.src_uri,
                    html[left.start():left.end() + 40])
    return html


def on_files(files, config):
    files.append(File.generated(config, "changelog.md", content=(ROOT / "CHANGELOG.md").read_text("utf-8")))
    return files


def on_page_markdown(markdown, page, config, files):
    if not page.file.src_uri.startswith("tutorials/"):
        return markdown
    namespace: dict[str, object] = {"__name__": "__tutorial__"}
    out: list[str] = []
    last = 0
    cwd = os.getcwd()
    with tempfile.TemporaryDirectory(prefix="robustmbs-docs-") as tmp:
        os.chdir(tmp)
        try:
            for k, m in enumerate(_BLOCK.finditer(markdown), start=1):
                out.append(markdown[last:m.end()])
                last = m.end()
                buf = io.StringIO()
                try:
                    with contextlib.redirect_stdout(buf):
                        exec(compile(m.group(1), f"{page.file.src_uri}, block {k}", "exec"), namespace)
                except Exception as exc:
                    where = f"{page.file.src_uri}: code block {k}"
                    raise PluginError(f"{where} failed: {type(exc).__name__}: {exc}") from exc
                text = buf.getvalue().rstrip()
                if text:
                    out.append(f"\n\nOutput:\n\n```text\n{text}\n```")
        finally:
            os.chdir(cwd)
    out.append(markdown[last:])
    return "".join(out)
