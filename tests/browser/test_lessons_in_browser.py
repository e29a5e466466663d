"""Every lesson, opened in JupyterLab in headless Chromium, runs clean and its widgets work.

What a student sees is checked here, not what the kernel prints (nbval does that): the notebook
opens, Edit > Clear Outputs of All Cells then Run > Run All Cells finishes with an execution
count in every code cell and no error output, every slider the lesson displays is rendered as a
``.widget-slider`` element, and dragging the first slider with the mouse (arrow keys as a
fallback) changes the output it drives. One full-page screenshot per lesson is saved under
ci-artifacts/browser/ (``NAME-failure.png`` instead when the lesson fails).

Off by default; run it with ``VISLAM_BROWSER=1 pytest tests/browser -p no:nbval -o addopts="" -s``
(see environment.md, section "Browser test").
"""

from __future__ import annotations

import io
import json
import os
import re
import time
from collections import Counter
from pathlib import Path

import pytest

OPEN_TIMEOUT = 60.0  # s: page load, cells in the DOM, kernel idle
RUN_TIMEOUT = float(os.environ.get("VISLAM_BROWSER_RUN_TIMEOUT", "600"))  # s: Run All Cells
WIDGET_TIMEOUT = 30.0  # s: widget views appear after the run
SLIDER_TIMEOUT = 60.0  # s: the output a slider drives is redrawn
VIEWPORT = {"width": 1280, "height": 900}
SHOT_VIEWPORT_HEIGHT = 2400  # px: the window while the screenshot slices are taken
MAX_SHOT_HEIGHT = 60000  # px of notebook in one screenshot

SLIDER_MODELS = {"IntSliderModel", "FloatSliderModel", "FloatLogSliderModel",
                 "IntRangeSliderModel", "FloatRangeSliderModel", "SelectionSliderModel",
                 "SelectionRangeSliderModel"}
WIDGET_VIEW = "application/vnd.jupyter.widget-view+json"
WIDGET_STATE = "application/vnd.jupyter.widget-state+json"
SLIDER_CALL = re.compile(r"\b(?:Int|Float|FloatLog|IntRange|FloatRange|Selection|SelectionRange)"
                         r"Slider\(|\binteract(?:ive)?\(")
IPY_MODEL = re.compile(r"IPY_MODEL_([0-9a-f]+)")

# One snapshot of the open notebook: prompts, errors, stderr, kernel status.
JS_STATE = r"""() => {
  const panel = document.querySelector('.jp-NotebookPanel');
  if (!panel) return null;
  const cells = [...panel.querySelectorAll('.jp-Cell')];
  const ind = document.querySelector('.jp-Notebook-ExecutionIndicator');
  const bar = document.querySelector('#jp-main-statusbar');
  const STDERR = '.jp-OutputArea-output[data-mime-type="application/vnd.jupyter.stderr"]';
  const ERROR_TEXT = /Traceback|\b\w*(Error|Exception)\b/;
  const pick = (sel) => cells.flatMap((c, i) => [...c.querySelectorAll(sel)]
      .map(o => ({cell: i, text: o.textContent.slice(0, 3000)})));
  return {
    ncells: cells.length,
    prompts: cells.map(c => c.classList.contains('jp-CodeCell')
        ? (c.querySelector('.jp-InputArea-prompt') || {textContent: ''}).textContent.trim() : null),
    // JupyterLab draws an error (a traceback) as stderr text: tell them apart by the text.
    errors: pick('.jp-OutputArea-output[data-mime-type="application/vnd.jupyter.error"], '
      + '.jp-OutputArea-output > .jp-RenderedText[data-mime-type="application/vnd.jupyter.error"]')
      .concat(pick(STDERR).filter(e => ERROR_TEXT.test(e.text))),
    stderr: pick(STDERR).filter(e => !ERROR_TEXT.test(e.text)),
    status: ind ? ind.getAttribute('data-status') : null,
    statusbar: bar ? bar.textContent : '',
  };
}"""

# What the widgets look like in the DOM.
JS_WIDGETS = """() => {
  const panel = document.querySelector('.jp-NotebookPanel');
  const outs = [...panel.querySelectorAll('.jp-OutputArea-output')];
  const top = outs.filter(o => !o.parentElement.closest('.jp-OutputArea-output'));
  const cfg = document.getElementById('jupyter-config-data');
  let exts = [];
  try { exts = JSON.parse(cfg.textContent).federated_extensions.map(e => e.name); } catch (e) {}
  return {
    sliders: panel.querySelectorAll('.jp-OutputArea-output .widget-slider').length,
    views: top.filter(o => o.querySelector('.jupyter-widgets')).length,
    broken: outs.filter(o => o.textContent.includes('Error displaying widget'))
        .map(o => o.textContent.slice(0, 300)),
    plain: top.filter(o => o.getAttribute('data-mime-type') === 'text/plain'
                           && /(Slider|Box|Output|interactive)\\(/.test(o.textContent))
        .map(o => o.textContent.slice(0, 200)),
    extensions: exts,
  };
}"""

# Everything the outputs show (images by their bytes, text by its content), widget readouts aside.
JS_SIGNATURE = """() => {
  const panel = document.querySelector('.jp-NotebookPanel');
  const parts = [];
  panel.querySelectorAll('.jp-OutputArea-output').forEach(o => {
    o.querySelectorAll('img').forEach(i => parts.push('img:' + i.src));
    o.querySelectorAll('.jp-RenderedText, .jp-RenderedHTMLCommon, .jp-RenderedLatex')
      .forEach(t => parts.push('text:' + t.textContent));
  });
  return parts;
}"""

# The notebook's own scroll area: where it sits in the window, how tall its content is.
JS_SCROLLER = """() => {
  const o = document.querySelector('.jp-NotebookPanel .jp-WindowedPanel-outer')
         || document.querySelector('.jp-NotebookPanel .jp-Notebook');
  o.classList.add('vislam-scroller');
  const cells = o.querySelectorAll('.jp-Cell');
  const last = cells.length ? cells[cells.length - 1] : o;
  const r = o.getBoundingClientRect();
  const bottom = last.getBoundingClientRect().bottom - r.top + o.scrollTop;
  return {top: Math.round(r.top), height: o.clientHeight,
          left: Math.round(r.left), width: Math.round(r.width),
          content: Math.ceil(Math.min(o.scrollHeight, bottom + 40)),
          page: document.documentElement.clientHeight};
}"""
JS_SCROLL_TO = """(y) => {
  const o = document.querySelector('.vislam-scroller'); o.scrollTop = y; return o.scrollTop;
}"""


def _read_lesson(path: Path) -> dict:
    """What the stored notebook says the browser must show."""
    nb = json.loads(path.read_text(encoding="utf-8"))
    cells = nb["cells"]
    src = ["".join(c["source"]) if isinstance(c["source"], list) else c["source"] for c in cells]
    code = [i for i, c in enumerate(cells) if c["cell_type"] == "code" and src[i].strip()]
    views = [o["data"][WIDGET_VIEW]["model_id"] for i in code for o in cells[i].get("outputs", [])
             if WIDGET_VIEW in o.get("data", {})]
    state = nb.get("metadata", {}).get("widgets", {}).get(WIDGET_STATE, {}).get("state", {})
    # Sliders reachable from a displayed view (children are "IPY_MODEL_<id>" references).
    seen, todo, sliders, dangling = set(), list(views), [], set()
    while todo:
        mid = todo.pop()
        if mid in seen:
            continue
        seen.add(mid)
        if mid not in state:
            dangling.add(mid)
            continue
        if state[mid].get("model_name") in SLIDER_MODELS:
            sliders.append(state[mid]["model_name"])
        todo.extend(IPY_MODEL.findall(json.dumps(state[mid].get("state", {}))))
    if dangling:  # references into models that were not stored: count every stored slider
        sliders = [m["model_name"] for m in state.values() if m.get("model_name") in SLIDER_MODELS]
    calls = sum(len(SLIDER_CALL.findall(src[i])) for i in code)
    return {
        "ncells": len(cells),
        "code": code,
        "first_line": {i: src[i].strip().splitlines()[0][:80] for i in code},
        "views": len(views),
        "sliders": sliders,
        "dangling": len(dangling),
        # Without stored widget state, count the slider constructors / interact calls in the source.
        "expected_sliders": len(sliders) if state else calls,
    }


def _fail(msg: str, page=None, shot: Path | None = None, console: list[str] | None = None):
    if page is not None and shot is not None:
        try:
            try:
                _full_page_screenshot(page, shot)
            except Exception:  # no notebook in the page: the window as it is
                page.set_viewport_size(VIEWPORT)
                page.screenshot(path=str(shot))
            msg += f"\nScreenshot of the failure: {shot}"
        except Exception as exc:  # the page may be gone
            msg += f"\n(no screenshot: {exc})"
    if console:
        counts = Counter(console)
        msg += "\nBrowser console errors:\n  " + "\n  ".join(
            f"{text}" + (f" (x{n})" if n > 1 else "") for text, n in list(counts.items())[-10:])
    pytest.fail(msg, pytrace=False)


def _poll(fn, timeout: float, interval: float = 0.5):
    """Call fn() until it returns a true value or ``timeout`` s pass; returns the last value."""
    deadline = time.monotonic() + timeout
    while True:
        value = fn()
        if value or time.monotonic() > deadline:
            return value
        time.sleep(interval)


def _click_menu(page, menu: str, item: str) -> None:
    page.locator(".lm-MenuBar-itemLabel", has_text=re.compile(rf"^{menu}$")).click(timeout=10_000)
    page.locator(".lm-Menu .lm-Menu-itemLabel",
                 has_text=re.compile(rf"^{re.escape(item)}$")).click(timeout=10_000)


def _settled_signature(page, timeout: float = 10.0) -> list[str]:
    """The outputs' signature once it stops changing (late images, MathJax typesetting)."""
    last = page.evaluate(JS_SIGNATURE)

    def same():
        nonlocal last
        page.wait_for_timeout(500)
        now = page.evaluate(JS_SIGNATURE)
        settled, last = now == last, now
        return settled

    _poll(same, timeout, interval=0)
    return last


def _move_slider(page, slider) -> tuple[str | None, str | None]:
    """Drag the slider's handle ~1/5 of its track (towards the side with room) and release,
    as a student would; fall back to arrow keys. Returns (value before, value after)."""
    handle = slider.locator(".noUi-handle").first
    handle.scroll_into_view_if_needed(timeout=10_000)
    value0 = handle.get_attribute("aria-valuenow")
    lo, hi = (float(handle.get_attribute(a) or 0) for a in ("aria-valuemin", "aria-valuemax"))
    up = value0 is None or float(value0) < (lo + hi) / 2
    track = slider.locator(".noUi-base").first.bounding_box()
    box = handle.bounding_box()
    if track and box:
        x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
        dx = (1 if up else -1) * max(10.0, track["width"] / 5)
        page.mouse.move(x, y)
        page.mouse.down()
        page.mouse.move(x + dx, y, steps=8)
        page.mouse.up()
        page.wait_for_timeout(300)
    for _ in range(3):  # the first key press after focusing can be swallowed
        if handle.get_attribute("aria-valuenow") != value0:
            break
        handle.focus()
        page.keyboard.press("ArrowRight" if up else "ArrowLeft")
        page.wait_for_timeout(300)
    return value0, handle.get_attribute("aria-valuenow")


def _full_page_screenshot(page, path: Path) -> None:
    """The notebook scrolls inside JupyterLab's window: capture it in slices, scrolled from
    top to bottom, and stitch them between JupyterLab's header and status bar (one PNG)."""
    from PIL import Image  # Pillow comes with matplotlib

    page.set_viewport_size({"width": VIEWPORT["width"], "height": SHOT_VIEWPORT_HEIGHT})
    page.wait_for_timeout(500)
    g = page.evaluate(JS_SCROLLER)
    width = VIEWPORT["width"]

    def grab(y0: int, h: int, x0: int = 0, w: int = width) -> Image.Image:
        clip = {"x": x0, "y": y0, "width": w, "height": h}
        return Image.open(io.BytesIO(page.screenshot(clip=clip))).convert("RGB")

    slices, y = [], 0
    content = min(g["content"], MAX_SHOT_HEIGHT)
    while y < content and len(slices) < 100:
        actual = page.evaluate(JS_SCROLL_TO, y)  # clamped at the end of the scroll range
        page.wait_for_timeout(200)
        off = y - actual
        h = min(g["height"] - off, content - y)
        if h <= 0:
            break
        slices.append(grab(g["top"] + off, h, g["left"], g["width"]))  # the notebook only
        y += h
    header = grab(0, g["top"])
    footer_h = g["page"] - g["top"] - g["height"]
    parts = [header, *slices] + ([grab(g["top"] + g["height"], footer_h)] if footer_h > 0 else [])
    sheet = Image.new("RGB", (width, sum(p.height for p in parts)), (238, 238, 238))
    top = 0
    for part in parts:
        sheet.paste(part, (g["left"] if part.width < width else 0, top))
        top += part.height
    sheet.save(path)
    page.evaluate(JS_SCROLL_TO, 0)


def test_lessons_present(browser_requirements, lesson_paths):
    """With the browser test on, there must be lessons to test."""
    assert lesson_paths, "no notebooks/*.ipynb found for the browser test"


def test_lesson_in_browser(lesson: Path, lab_server, browser, artifacts_dir):
    info = _read_lesson(lesson)
    name = lesson.stem
    original = lesson.read_bytes()
    shot = artifacts_dir / f"{name}.png"
    fail_shot = artifacts_dir / f"{name}-failure.png"
    for old in (shot, fail_shot):
        old.unlink(missing_ok=True)
    rel = lesson.resolve().relative_to(lab_server.root).as_posix()
    console: list[str] = []
    timings: dict[str, float] = {}
    t0 = time.monotonic()

    context = browser.new_context(viewport=VIEWPORT)
    page = context.new_page()
    page.on("console", lambda m: console.append(m.text.splitlines()[0][:300])
            if m.type == "error" and m.text else None)
    page.on("pageerror", lambda e: console.append(f"page error: {str(e).splitlines()[0][:300]}"))
    try:
        # 1. Open the lesson in a fresh workspace and wait for its kernel.
        try:
            workspace = "vislam-" + re.sub(r"[^A-Za-z0-9_-]", "-", name)
            page.goto(lab_server.lab_url(rel, workspace), timeout=OPEN_TIMEOUT * 1000)
        except Exception as exc:
            _fail(f"{rel}: JupyterLab page did not load within {OPEN_TIMEOUT:.0f} s: {exc}\n"
                  f"JupyterLab log:\n{lab_server.log_tail()}", page, fail_shot, console)

        def opened():
            st = page.evaluate(JS_STATE)
            return st if st and st["ncells"] == info["ncells"] and st["status"] == "idle" else None

        if not _poll(opened, OPEN_TIMEOUT):
            st = page.evaluate(JS_STATE) or {}
            _fail(f"{rel}: the lesson did not open within {OPEN_TIMEOUT:.0f} s: "
                  f"{st.get('ncells', 0)} of {info['ncells']} cells in the page, kernel status "
                  f"{st.get('status')!r} (status bar: {st.get('statusbar', '')[:120]!r}).\n"
                  f"JupyterLab log:\n{lab_server.log_tail()}", page, fail_shot, console)
        timings["open"] = time.monotonic() - t0
        left = page.locator(".jp-SideBar.jp-mod-left .lm-TabBar-tab.lm-mod-current")
        if left.count():
            left.first.click()  # fold the file browser away: more room for the lesson

        # 2. Clear the stored outputs (so every count below is new), then Run All Cells.
        _click_menu(page, "Edit", "Clear Outputs of All Cells")
        _poll(lambda: all(p in ("[ ]:", "") for p in page.evaluate(JS_STATE)["prompts"]
                          if p is not None), 10)
        t1 = time.monotonic()
        _click_menu(page, "Run", "Run All Cells")

        def finished():
            st = page.evaluate(JS_STATE)
            done = all(re.fullmatch(r"\[\d+\]:", st["prompts"][i]) for i in info["code"])
            running = any(p == "[*]:" for p in st["prompts"] if p)
            if (done and st["status"] == "idle") or (st["errors"] and not running):
                return st
            return None

        st = _poll(finished, RUN_TIMEOUT)
        timings["run all"] = time.monotonic() - t1
        if not st:
            st = page.evaluate(JS_STATE)
            pending = [f"cell {i} {st['prompts'][i]} {info['first_line'][i]!r}"
                       for i in info["code"] if not re.fullmatch(r"\[\d+\]:", st["prompts"][i])]
            _fail(f"{rel}: Run All Cells did not finish within {RUN_TIMEOUT:.0f} s "
                  f"(VISLAM_BROWSER_RUN_TIMEOUT); kernel status {st['status']!r}; "
                  "cells not done:\n  "
                  + "\n  ".join(pending[:10]), page, fail_shot, console)

        # 3. No error output in any cell (stderr only fails when it carries a traceback/error).
        bad = st["errors"]
        if bad:
            _fail(f"{rel}: error output in the browser run:\n"
                  + "\n".join(f"--- cell {e['cell']}:\n{e['text'][:1500]}" for e in bad),
                  page, fail_shot, console)
        for e in st["stderr"]:
            print(f"[browser] {rel}: stderr in cell {e['cell']}: {e['text'][:200]!r}")

        # 4. Every slider the lesson displays is rendered.
        need = info["expected_sliders"]
        if info["dangling"]:
            print(f"[browser] {rel}: note: its stored widget state refers to {info['dangling']} "
                  "model(s) that are not stored (widget ids renamed inconsistently?)")
        if need == 0:
            _fail(f"{rel}: the lesson displays no slider (no slider model in its stored "
                  "metadata.widgets reachable from a widget output, and no slider/interact call "
                  "in its code); the browser test expects at least one slider per lesson. "
                  "Re-execute it with `vislam execute` so its widget state is stored.",
                  page, fail_shot, console)
        t2 = time.monotonic()

        def rendered():
            w = page.evaluate(JS_WIDGETS)
            return w if w["sliders"] >= need and w["views"] >= info["views"] else None

        w = _poll(rendered, WIDGET_TIMEOUT) or page.evaluate(JS_WIDGETS)
        timings["widgets"] = time.monotonic() - t2
        if w["sliders"] < need or w["views"] < info["views"]:
            kinds = ", ".join(f"{n} {k.removesuffix('Model')}"
                              for k, n in Counter(info["sliders"]).items())
            manager = "@jupyter-widgets/jupyterlab-manager"
            _fail(f"{rel}: the widgets did not render in JupyterLab: {w['sliders']} slider "
                  f"element(s) (.widget-slider) in the page, the lesson displays {need} "
                  f"({kinds or 'counted in the source'}); {w['views']} of "
                  f"{info['views']} widget outputs rendered as widgets.\n"
                  f"Shown as plain text instead: {w['plain'][:3]}\n"
                  f"Widget errors: {w['broken'][:3]}\n"
                  f"Lab extensions loaded: {w['extensions']} ("
                  + ("has" if manager in w["extensions"] else "NO")
                  + f" {manager}). Check that jupyterlab_widgets is installed in this environment "
                  "(`python -m pip show jupyterlab_widgets`, "
                  "`python -m jupyter labextension list`) and matches ipywidgets.",
                  page, fail_shot, console)

        # 5. Moving the first slider redraws what it drives.
        t3 = time.monotonic()
        slider = page.locator(".jp-NotebookPanel .jp-OutputArea-output .widget-slider").first
        label = (slider.locator(".widget-label").first.text_content() or "").strip()
        before = _settled_signature(page)
        value0, value1 = _move_slider(page, slider)
        if value1 == value0:
            _fail(f"{rel}: the first slider ({label!r}) did not move when dragged with the mouse "
                  f"or stepped with the arrow keys (value stays {value0})", page, fail_shot,
                  console)
        n_img = sum(p.startswith("img:") for p in before)

        def redrawn():
            st = page.evaluate(JS_STATE)
            if any(p == "[*]:" for p in st["prompts"] if p) or st["status"] != "idle":
                return None
            after = page.evaluate(JS_SIGNATURE)
            if after == before or sum(p.startswith("img:") for p in after) < n_img:
                return None  # not redrawn yet (an Output widget clears before it draws)
            page.wait_for_timeout(500)
            return after if page.evaluate(JS_SIGNATURE) == after else None

        after = _poll(redrawn, SLIDER_TIMEOUT)
        timings["slider"] = time.monotonic() - t3
        if not after:
            _fail(f"{rel}: moving the first slider ({label!r}, {value0} -> {value1}) changed no "
                  f"output within {SLIDER_TIMEOUT:.0f} s (images and text of every output are "
                  "the same)", page, fail_shot, console)
        changed = sorted({p.split(":", 1)[0] for p in set(after) ^ set(before)})
        st = page.evaluate(JS_STATE)
        if st["errors"]:
            _fail(f"{rel}: error output after moving the slider {label!r}:\n"
                  + "\n".join(e["text"][:1500] for e in st["errors"]), page, fail_shot, console)

        # 6. One full-page screenshot per lesson.
        _full_page_screenshot(page, shot)
        timings["total"] = time.monotonic() - t0
        print(f"[browser] {rel}: {len(info['code'])} code cells ran, {w['sliders']} sliders "
              f"rendered (needed {need}), slider {label!r} {value0} -> {value1} changed the "
              f"{'/'.join(changed)} output; "
              + ", ".join(f"{k} took {v:.1f} s" for k, v in timings.items()))
        print(f"[browser] screenshot: {shot}")
    finally:
        context.close()
        lab_server.shut_down_kernels(rel)
        if lesson.read_bytes() != original:  # autosave is off: a browser run never edits a lesson
            lesson.write_bytes(original)
            pytest.fail(f"{rel} was modified during the browser run; restored it", pytrace=False)
