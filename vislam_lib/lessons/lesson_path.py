"""The lesson path as one picture: each lesson in order with one of its own figures.

The figures are the PNG outputs stored in the notebooks (read as plain JSON: no kernel
runs). A lesson chooses its figure by tagging a code cell ``lesson-path`` (the first PNG of
the first tagged cell is used); without a tag, the lesson's first PNG output is used. The
picture is regenerated with::

    python -m vislam_lib.lessons.lesson_path --out docs/lesson_path.png

The panel title is ``NN  title``, the title taken from the lesson's first Markdown heading:

>>> lesson_title("# Lesson 02 — IMU localization: the EKF prediction on $SE(3)$")
'IMU localization'
>>> lesson_title("# Lesson 01 — Lie algebra of rotations and rigid motions")
'Lie algebra of rotations and rigid motions'
"""

from __future__ import annotations

import argparse
import base64
import io
import json
import re
import sys
import textwrap
from dataclasses import dataclass
from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.image import imread
from matplotlib.lines import Line2D
from matplotlib.patches import FancyArrowPatch

from vislam_lib.core.errors import InputError
from vislam_lib.data.atomic import atomic_open

__all__ = ["TAG", "Lesson", "lesson_title", "read_lessons", "lesson_path_figure", "main"]

TAG = "lesson-path"  # the cell tag a lesson uses to choose its figure
DPI = 100
_NOTEBOOK = re.compile(r"^(\d\d)_.+\.ipynb$")


@dataclass(frozen=True)
class Lesson:
    """One lesson of the path: its number, its short title and its chosen figure (PNG bytes)."""

    number: str  # "00", "01", ...
    title: str
    png: bytes
    notebook: str  # the notebook's file name, for messages


def lesson_title(heading: str) -> str:
    """The short title of a lesson heading: the text after "—" (if any), cut at the first
    ":" or ",", without Markdown's ``#`` and TeX's ``$``."""
    text = heading.strip().lstrip("#").strip()
    if "—" in text:
        text = text.split("—", 1)[1]
    text = re.split(r"[:,]", text, maxsplit=1)[0]
    return text.replace("$", "").strip()


def _source(cell: dict) -> str:
    src = cell.get("source", "")
    return "".join(src) if isinstance(src, list) else src


def _pngs(cell: dict) -> list[bytes]:
    found = []
    for out in cell.get("outputs", []):
        data = out.get("data", {}).get("image/png")
        if data is not None:
            found.append(base64.b64decode("".join(data) if isinstance(data, list) else data))
    return found


def _read_lesson(path: Path) -> Lesson:
    number = _NOTEBOOK.match(path.name).group(1)
    try:
        cells = json.loads(path.read_text(encoding="utf-8"))["cells"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise InputError(f"lesson path: {path.name} is no readable notebook "
                         f"(expected nbformat JSON with 'cells'; found {exc})") from None
    heading = next((line for cell in cells if cell.get("cell_type") == "markdown"
                    for line in _source(cell).splitlines() if line.startswith("#")), None)
    fallback = path.stem.split("_", 1)[1].replace("_", " ")
    title = (lesson_title(heading) if heading else "") or fallback
    code = [cell for cell in cells if cell.get("cell_type") == "code"]
    tagged = [cell for cell in code if TAG in cell.get("metadata", {}).get("tags", [])]
    if tagged:
        pngs = _pngs(tagged[0])
        if not pngs:
            raise InputError(f"lesson path: {path.name}: the first cell tagged '{TAG}' has "
                             "no PNG output (expected a stored figure; run the lesson first)")
    else:
        pngs = [png for cell in code for png in _pngs(cell)]
        if not pngs:
            raise InputError(f"lesson path: {path.name} has no PNG output (expected at "
                             "least one stored figure; run the lesson first)")
    return Lesson(number, title, pngs[0], path.name)


def read_lessons(notebooks_dir: str | Path) -> list[Lesson]:
    """The lessons ``NN_*.ipynb`` of ``notebooks_dir`` in order, each with its figure."""
    folder = Path(notebooks_dir)
    paths = sorted(p for p in folder.glob("*.ipynb") if _NOTEBOOK.match(p.name))
    if not paths:
        raise InputError(f"lesson path: no lessons in {folder} "
                         "(expected notebooks named NN_*.ipynb; found none)")
    return [_read_lesson(p) for p in paths]


def lesson_path_figure(notebooks_dir: str | Path, out_png: str | Path | None = None, *,
                       width: float = 14.0, columns: int = 4) -> Figure:
    """Compose the lesson path: one panel per lesson (its figure scaled down, titled
    "NN  title"), ``columns`` panels a row, arrows between panels in lesson order.

    Writes ``out_png`` (if given) at a fixed DPI without date or version metadata, so the
    bytes depend only on the notebooks. Returns the Figure (not managed by pyplot); its
    axes are the panels, one per lesson.
    """
    lessons = read_lessons(notebooks_dir)
    if width <= 0 or columns < 1:
        raise InputError(f"lesson path: expected width > 0 and columns >= 1; "
                         f"found width={width}, columns={columns}")
    cols = min(columns, len(lessons))
    rows = -(-len(lessons) // cols)
    # Geometry in inches: each panel is a title band over an image box; the image hangs
    # from the top of its box (anchor "N"), so titles and image tops line up in a row.
    margin, gap, title_h, row_gap = 0.1, 0.5, 0.5, 0.5
    panel_w = (width - 2 * margin - (cols - 1) * gap) / cols
    image_h = panel_w * 0.62
    height = 2 * margin + rows * (title_h + image_h) + (rows - 1) * row_gap
    fig = Figure(figsize=(width, height), dpi=DPI)
    FigureCanvasAgg(fig)
    chars = max(12, int(panel_w * 72 / (0.62 * 12)))  # characters a line holds at 12 pt
    boxes = []  # (left, bottom, right, top) of each image box, in figure fractions
    for k, lesson in enumerate(lessons):
        r, c = divmod(k, cols)
        x0 = margin + c * (panel_w + gap)
        y_title = height - margin - r * (title_h + image_h + row_gap)
        y_top = y_title - title_h
        box = (x0 / width, (y_top - image_h) / height, panel_w / width, image_h / height)
        ax = fig.add_axes(box, anchor="N")
        ax.imshow(imread(io.BytesIO(lesson.png), format="png"), interpolation="antialiased")
        ax.set_axis_off()
        fig.text((x0 + panel_w / 2) / width, (y_title - 0.05) / height,
                 textwrap.fill(f"{lesson.number}  {lesson.title}", chars), ha="center",
                 va="top", fontsize=12, fontweight="bold", linespacing=1.1)
        boxes.append((box[0], box[1], box[0] + box[2], box[1] + box[3]))
    arrow = {"arrowstyle": "-|>", "mutation_scale": 20, "lw": 2.2, "color": "0.4"}
    pad = 0.08 * gap / width
    for k in range(len(lessons) - 1):
        (l0, b0, r0, t0), (l1, _, r1, t1) = boxes[k], boxes[k + 1]
        if (k + 1) % cols:  # the next panel is to the right
            y = b0 + 0.6 * (t0 - b0)
            fig.add_artist(FancyArrowPatch((r0 + pad, y), (l1 - pad, y),
                                           transform=fig.transFigure, **arrow))
        else:  # the next panel starts the next row: down, back left along the gap, down
            y_mid = b0 - row_gap / 2 / height
            x_from, x_to = (l0 + r0) / 2, (l1 + r1) / 2
            fig.add_artist(Line2D([x_from, x_from, x_to], [b0, y_mid, y_mid],
                                  transform=fig.transFigure, lw=2.2, color="0.4"))
            fig.add_artist(FancyArrowPatch((x_to, y_mid), (x_to, t1 + (title_h - 0.02) / height),
                                           transform=fig.transFigure, **arrow))
    if out_png is not None:
        out = Path(out_png)
        out.parent.mkdir(parents=True, exist_ok=True)
        with atomic_open(out, "wb") as f:  # the old picture or the whole new one
            fig.savefig(f, dpi=DPI, format="png", facecolor="white",
                        metadata={"Software": None})
    return fig


def main(argv: list[str] | None = None) -> int:
    """``python -m vislam_lib.lessons.lesson_path --out FILE [--notebooks DIR]``."""
    parser = argparse.ArgumentParser(
        prog="python -m vislam_lib.lessons.lesson_path",
        description="Draw the lesson path: each lesson with one of its stored figures.")
    parser.add_argument("--out", required=True, help="the PNG file to write")
    parser.add_argument("--notebooks", default="notebooks",
                        help="the folder of the NN_*.ipynb lessons (default: notebooks)")
    parser.add_argument("--width", type=float, default=14.0, help="width in inches")
    args = parser.parse_args(argv)
    try:
        fig = lesson_path_figure(args.notebooks, args.out, width=args.width)
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {args.out} ({len(fig.axes)} lessons)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
