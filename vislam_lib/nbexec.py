"""Re-execute lesson notebooks and store their outputs deterministically.

``vislam execute notebooks/*.ipynb`` runs each notebook with nbclient in its own
folder (kernel ``python3``, timings off, widget state stored) and writes it back.
Widget model ids are random UUIDs; they are renamed to ids derived from the notebook
name and their order, so that re-executing an unchanged lesson gives the same bytes.
"""

from __future__ import annotations

import json
import re
import uuid
from pathlib import Path

__all__ = ["execute_notebook"]

_UUID = re.compile(r"(?<![0-9a-f])[0-9a-f]{32}(?![0-9a-f])")  # also inside IPY_MODEL_<id>


def _stable_widget_ids(text: str, name: str) -> str:
    mapping: dict[str, str] = {}

    def repl(m: re.Match) -> str:
        old = m.group(0)
        if old not in mapping:
            mapping[old] = uuid.uuid5(uuid.NAMESPACE_URL, f"vislam/{name}/{len(mapping)}").hex
        return mapping[old]

    return _UUID.sub(repl, text)


def execute_notebook(path, timeout: int = 900, kernel_name: str = "python3") -> Path:
    """Execute the notebook at ``path`` in place; returns its path."""
    import nbformat
    from nbclient import NotebookClient

    path = Path(path)
    nb = nbformat.read(path, as_version=4)
    client = NotebookClient(
        nb,
        timeout=timeout,
        kernel_name=kernel_name,
        resources={"metadata": {"path": str(path.parent.resolve())}},
        record_timing=False,
        store_widget_state=True,
    )
    client.execute()
    text = nbformat.writes(nb) + "\n"
    text = _stable_widget_ids(text, path.stem)
    json.loads(text)  # still valid JSON
    path.write_text(text, encoding="utf-8")
    return path
