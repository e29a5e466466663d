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


def _widget_order(nb) -> list[str]:
    """Widget model ids in an order that does not depend on their random values: the
    models each output displays, cell by cell, then the models they reference (breadth
    first, attributes in name order), then any others by their content."""
    state = nb.get("metadata", {}).get("widgets", {}).get(
        "application/vnd.jupyter.widget-state+json", {}).get("state", {})
    order: list[str] = []
    seen: set[str] = set()

    def visit(mid: str) -> None:
        queue = [mid]
        while queue:
            m = queue.pop(0)
            if m in seen:
                continue
            seen.add(m)
            order.append(m)
            attrs = state.get(m, {}).get("state", {})
            for key in sorted(attrs):
                queue.extend(r.split("IPY_MODEL_", 1)[1] for r in _refs(attrs[key]))

    for cell in nb.get("cells", []):
        for out in cell.get("outputs", []):
            view = out.get("data", {}).get("application/vnd.jupyter.widget-view+json")
            if view and "model_id" in view:
                visit(view["model_id"])
    rest = [m for m in state if m not in seen]
    for m in sorted(rest, key=lambda m: _UUID.sub("ID", json.dumps(state[m], sort_keys=True))):
        visit(m)
    return order


def _refs(value):
    if isinstance(value, str) and value.startswith("IPY_MODEL_"):
        yield value
    elif isinstance(value, list | tuple):
        for v in value:
            yield from _refs(v)
    elif isinstance(value, dict):
        for k in sorted(value):
            yield from _refs(value[k])


def _stable_widget_ids(nb, name: str) -> str:
    """The notebook as text, its widget model ids renamed to uuid5(notebook, rank)."""
    import nbformat

    text = nbformat.writes(nb)
    mapping = {old: uuid.uuid5(uuid.NAMESPACE_URL, f"vislam/{name}/{i}").hex
               for i, old in enumerate(_widget_order(json.loads(text)))}
    text = _UUID.sub(lambda m: mapping.get(m.group(0), m.group(0)), text)
    # re-dump so the state dict is sorted by the new ids
    return nbformat.writes(nbformat.reads(text, as_version=4)) + "\n"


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
        coalesce_streams=True,  # one stdout output per cell, however the kernel chunked it
    )
    client.execute()
    text = _stable_widget_ids(nb, path.stem)
    path.write_text(text, encoding="utf-8")
    return path
