"""mkdocs hooks: the notebooks in ``notebooks/`` become pages under ``notebooks/`` (rendered by mkdocs-jupyter,
not executed) and fill the "Notebooks" section of the nav, so a new notebook needs no edit here."""

import json
import pathlib

from mkdocs.plugins import event_priority
from mkdocs.structure.files import File

ROOT = pathlib.Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))


def _title(path: pathlib.Path) -> str:
    """The notebook's first markdown heading, else its file name."""
    for cell in json.loads(path.read_text())["cells"]:
        if cell["cell_type"] == "markdown":
            for line in "".join(cell["source"]).splitlines():
                if line.startswith("# "):
                    return line[2:].split(":")[0].strip()
    return path.stem.replace("_", " ")


def on_config(config):
    for entry in config["nav"]:
        if isinstance(entry, dict) and "Notebooks" in entry:
            entry["Notebooks"] = [{_title(p): f"notebooks/{p.name}"} for p in NOTEBOOKS]
    return config


@event_priority(100)  # before mkdocs-jupyter's on_files, which turns .ipynb files into pages
def on_files(files, config):
    for path in NOTEBOOKS:
        files.append(File(f"notebooks/{path.name}", str(ROOT), config["site_dir"], config["use_directory_urls"]))
    return files
