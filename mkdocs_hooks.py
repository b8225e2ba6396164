"""MkDocs hooks of the documentation site (mkdocs.yml: ``hooks``).

* ``changelog.md`` is generated from the repository's CHANGELOG.md (one copy of the text).
* The Python code blocks of the tutorials run while the site builds, in one namespace per
  page and in a temporary working directory, and their printed output is shown under each
  block: a tutorial that no longer runs fails the build (``mkdocs build --strict``), so the
  tutorials cannot rot. A block fenced as ```` ```python norun ```` is shown, not run.
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import tempfile
from pathlib import Path

from mkdocs.exceptions import PluginError
from mkdocs.structure.files import File

ROOT = Path(__file__).resolve().parent
_BLOCK = re.compile(r"^```python[ \t]*\n(.*?)^```[ \t]*$", re.S | re.M)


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
