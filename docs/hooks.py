"""mkdocs hooks: the notebooks in ``notebooks/`` become pages under ``notebooks/`` (rendered by mkdocs-jupyter,
not executed) and fill the "Notebooks" section of the nav, so a new notebook needs no edit here; the API page
covers all of ``corojax.__all__``; lists in docstrings render without a blank line before them."""

import ast
import json
import pathlib
import re

from markdown.extensions import Extension
from markdown.preprocessors import Preprocessor

from mkdocs.plugins import event_priority
from mkdocs.structure.files import File

ROOT = pathlib.Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))


def public_names() -> list[str]:
    """``corojax.__all__``, read from the source (nothing imported)."""
    tree = ast.parse((ROOT / "corojax" / "__init__.py").read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(getattr(t, "id", None) == "__all__" for t in node.targets):
            return list(ast.literal_eval(node.value))
    raise RuntimeError("corojax/__init__.py defines no __all__")


def _title(path: pathlib.Path) -> str:
    """The notebook's first markdown heading, else its file name."""
    for cell in json.loads(path.read_text())["cells"]:
        if cell["cell_type"] == "markdown":
            for line in "".join(cell["source"]).splitlines():
                if line.startswith("# "):
                    return line[2:].split(":")[0].strip()
    return path.stem.replace("_", " ")


@event_priority(100)  # before mkdocs-jupyter's on_files, which turns .ipynb files into pages
def on_files(files, config):
    for path in NOTEBOOKS:
        files.append(File(f"notebooks/{path.name}", str(ROOT), config["site_dir"], config["use_directory_urls"]))
    return files


class _ListAfterParagraph(Preprocessor):
    """Docstrings write ``**Arguments:**`` directly followed by ``- item`` lines (the diffrax style); Markdown needs
    a blank line before a list, so insert one (outside code fences); Sphinx roles (``:class:`~corojax.Scene```)
    become inline code."""

    ITEM = re.compile(r"^\s*(?:[-*+]|\d+\.)\s")
    ROLE = re.compile(r":(?:class|func|meth|mod|attr|data|obj):`(~?)([\w.]+)`")  # Sphinx roles -> code

    def _role(self, m):
        return f"`{m.group(2).rsplit('.', 1)[-1] if m.group(1) else m.group(2)}`"

    def run(self, lines):
        out, fence, prev = [], False, ""
        for line in lines:
            if line.lstrip().startswith(("```", "~~~")):
                fence = not fence
            elif (not fence and self.ITEM.match(line) and prev.strip() and not self.ITEM.match(prev)
                  and not prev.startswith((" ", "\t"))):
                out.append("")
            out.append(line if fence else self.ROLE.sub(self._role, line))
            prev = line
        return out


class _DocstringLists(Extension):
    def extendMarkdown(self, md):
        md.preprocessors.register(_ListAfterParagraph(md), "docstring_lists", 25)


@event_priority(100)  # before mkdocstrings reads the extensions
def on_config(config):
    config["markdown_extensions"].append(_DocstringLists())
    for entry in config["nav"]:
        if isinstance(entry, dict) and "Notebooks" in entry:
            entry["Notebooks"] = [{_title(p): f"notebooks/{p.name}"} for p in NOTEBOOKS]
    return config


def on_page_markdown(markdown, page, config, files):
    """The API page documents every name of ``corojax.__all__``: names its sections do not list yet are
    appended under "Other names"."""
    if page.file.src_uri != "api.md":
        return markdown
    missing = [n for n in public_names() if re.search(rf"^::: corojax\.{n}$", markdown, re.M) is None]
    if missing:
        markdown += "\n## Other names\n\n" + "\n\n".join(f"::: corojax.{n}" for n in missing) + "\n"
    return markdown
