"""The lesson path picture (vislam_lib.lessons.lesson_path): one panel per lesson, each
the lesson's chosen stored figure, read from the notebooks' JSON without a kernel."""

import base64
import io
import json
from pathlib import Path

import matplotlib.pyplot as plt
import pytest

from vislam_lib.core.errors import InputError
from vislam_lib.lessons import lesson_path
from vislam_lib.lessons.lesson_path import lesson_path_figure, main, read_lessons

NOTEBOOKS = Path(__file__).resolve().parents[2] / "notebooks"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _png(w_in: float, h_in: float) -> bytes:
    fig, ax = plt.subplots(figsize=(w_in, h_in), dpi=50)
    ax.plot([0, 1], [0, 1])
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    return buf.getvalue()


def _code(pngs=(), tags=()):
    outputs = [{"output_type": "display_data", "metadata": {},
                "data": {"image/png": base64.b64encode(p).decode(), "text/plain": ["<Figure>"]}}
               for p in pngs]
    return {"cell_type": "code", "metadata": {"tags": list(tags)}, "source": ["plot()"],
            "execution_count": 1, "outputs": outputs}


def _markdown(text):
    return {"cell_type": "markdown", "metadata": {}, "source": [text]}


def _write(path: Path, cells):
    path.write_text(json.dumps({"cells": cells, "metadata": {}, "nbformat": 4,
                                "nbformat_minor": 5}))


@pytest.fixture
def lessons_dir(tmp_path):
    first, second, third = _png(4, 3), _png(3, 3), _png(6, 2)
    _write(tmp_path / "00_alpha.ipynb",
           [_markdown("# Lesson 00 — Alpha: the start, in brief"), _code([first])])
    _write(tmp_path / "01_beta.ipynb",
           [_markdown("# Lesson 01 — Beta"), _code([second]), _code([third], tags=["lesson-path"])])
    (tmp_path / "notes.ipynb").write_text("not a lesson")  # no NN_ prefix: ignored
    return tmp_path, (first, second, third)


def test_the_tagged_figure_is_chosen_else_the_first(lessons_dir):
    folder, (first, _, third) = lessons_dir
    lessons = read_lessons(folder)
    assert [(x.number, x.title) for x in lessons] == [("00", "Alpha"), ("01", "Beta")]
    assert lessons[0].png == first
    assert lessons[1].png == third


def test_a_picture_is_made_from_synthetic_lessons(lessons_dir, tmp_path):
    folder, _ = lessons_dir
    out = tmp_path / "sub" / "path.png"
    fig = lesson_path_figure(folder, out, width=8.0)
    assert len(fig.axes) == 2
    data = out.read_bytes()
    assert data[:8] == PNG_MAGIC
    width_px = int.from_bytes(data[16:20], "big")
    height_px = int.from_bytes(data[20:24], "big")
    assert width_px == 8 * lesson_path.DPI
    assert 0 < height_px < width_px  # one row of two panels
    assert b"Software" not in data and b"matplotlib" not in data.lower()


def test_a_lesson_without_png_is_named(lessons_dir):
    folder, _ = lessons_dir
    _write(folder / "02_gamma.ipynb", [_markdown("# Lesson 02 — Gamma"), _code()])
    with pytest.raises(InputError, match=r"02_gamma\.ipynb has no PNG output"):
        lesson_path_figure(folder)


def test_a_tagged_cell_without_png_is_named(tmp_path):
    _write(tmp_path / "03_delta.ipynb", [_code([_png(2, 2)]), _code(tags=["lesson-path"])])
    with pytest.raises(InputError, match=r"03_delta\.ipynb: the first cell tagged"):
        read_lessons(tmp_path)


def test_a_folder_without_lessons_is_refused(tmp_path, capsys):
    with pytest.raises(InputError, match="no lessons in"):
        lesson_path_figure(tmp_path)
    assert main(["--notebooks", str(tmp_path), "--out", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: lesson path: no lessons in") and err.count("\n") == 1


def test_the_real_lessons_give_one_panel_each_and_the_same_bytes_twice(tmp_path, capsys):
    n_lessons = len([p for p in NOTEBOOKS.glob("[0-9][0-9]_*.ipynb")])
    assert n_lessons >= 7
    a, b = tmp_path / "a.png", tmp_path / "b.png"
    fig = lesson_path_figure(NOTEBOOKS, a)
    assert len(fig.axes) == n_lessons
    assert main(["--notebooks", str(NOTEBOOKS), "--out", str(b)]) == 0
    assert f"({n_lessons} lessons)" in capsys.readouterr().out
    assert a.read_bytes()[:8] == PNG_MAGIC
    assert a.read_bytes() == b.read_bytes()
