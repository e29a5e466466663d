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

from .grading import _ANSI, bound_message_waits, exercise_title

__all__ = ["execute_notebook", "ExecutionError"]


class ExecutionError(RuntimeError):
    """A lesson cell failed or timed out while ``vislam execute`` ran it."""


def _first_line(text: str) -> str:
    return next((ln.strip() for ln in _ANSI.sub("", text).splitlines() if ln.strip()), "")


def _running_cell(nb) -> str:
    """The cell nbclient stopped at (the one with an error output, else the first code cell
    after the last one with an execution count), as ``cell N under “<section heading>”``."""
    code = [i for i, c in enumerate(nb.cells) if c.cell_type == "code"]
    failed = [i for i in code if any(o.get("output_type") == "error"
                                     for o in nb.cells[i].get("outputs", []))]
    last = max((i for i in code if nb.cells[i].get("execution_count")), default=-1)
    i = failed[0] if failed else next((i for i in code if i > last), last)
    title = exercise_title(nb, i) if i >= 0 else ""
    return f"cell {i + 1}" + (f" under “{title}”" if title else "")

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


def execute_notebook(path, timeout: int = 600, kernel_name: str = "python3") -> Path:
    """Execute the notebook at ``path`` in place; returns its path. Each cell has
    ``timeout`` s; every wait for a kernel message is bounded (:func:`bound_message_waits`:
    widget cells keep their live comms here, their state is stored). A cell that fails or
    times out raises :class:`ExecutionError` naming the notebook, the cell and its section;
    the notebook is then left as it was."""
    import nbformat
    from nbclient import NotebookClient
    from nbclient.exceptions import CellExecutionError, CellTimeoutError, DeadKernelError

    bound_message_waits()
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
    try:
        client.execute()
    except (CellExecutionError, CellTimeoutError, DeadKernelError) as err:
        what = (f"{err.ename}: {_first_line(err.evalue)}" if getattr(err, "ename", None)
                else f"{type(err).__name__}: {_first_line(str(err))}")
        raise ExecutionError(f"{path}: {_running_cell(nb)}: {what}") from err
    text = _stable_widget_ids(nb, path.stem)
    path.write_text(text, encoding="utf-8")
    return path
