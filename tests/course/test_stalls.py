"""No run can stall silently: every wait for a kernel message is bounded (a missed wake-up,
jupyter/nbclient#312, costs at most POLL_INTERVAL, not the cell timeout), and a cell that
fails or times out in `vislam execute` names the lesson, the cell and its section."""

from __future__ import annotations

import asyncio
import time
from queue import Empty

import nbformat
import pytest
from jupyter_client.channels import AsyncZMQSocketChannel

from vislam_lib.course.execute import ExecutionError, execute_notebook
from vislam_lib.course.grading import POLL_INTERVAL, bound_message_waits


class MissedWakeUp:
    """A socket whose first poll misses the message that has arrived: it returns nothing
    only when its timeout fires (what a stalled run shows); a later poll sees it at once."""

    def __init__(self):
        self.polls = []

    async def poll(self, timeout_ms=None):
        self.polls.append(timeout_ms)
        if len(self.polls) == 1:
            await asyncio.sleep((timeout_ms or 0) / 1000)
            return 0
        return 1


def channel():
    ch = AsyncZMQSocketChannel.__new__(AsyncZMQSocketChannel)
    ch.socket = MissedWakeUp()

    async def recv(**_):
        return {"msg_type": "execute_reply"}

    ch._recv = recv
    return ch


def test_a_missed_wake_up_costs_one_poll_interval_not_the_cell_timeout():
    bound_message_waits()
    ch = channel()
    start = time.monotonic()
    msg = asyncio.run(ch.get_msg(timeout=30))
    assert msg == {"msg_type": "execute_reply"}
    assert time.monotonic() - start < POLL_INTERVAL + 0.5
    assert ch.socket.polls[0] == int(POLL_INTERVAL * 1000)  # no poll waits longer


def test_no_message_still_times_out_at_the_callers_deadline():
    bound_message_waits()
    ch = channel()
    ch.socket.poll = lambda timeout_ms=None: asyncio.sleep((timeout_ms or 0) / 1000, result=0)
    start = time.monotonic()
    with pytest.raises(Empty):
        asyncio.run(ch.get_msg(timeout=2.5))
    assert 2.4 < time.monotonic() - start < 2.5 + POLL_INTERVAL


def test_vislam_execute_names_the_lesson_cell_and_section_of_a_stall(tmp_path):
    path = tmp_path / "09_demo.ipynb"
    nb = nbformat.v4.new_notebook(cells=[
        nbformat.v4.new_markdown_cell("## 3. Exercises\n\n### Exercise 1 — wait (1 point)"),
        nbformat.v4.new_code_cell("import time\ntime.sleep(30)")])
    nbformat.write(nb, path)
    before = path.read_bytes()
    start = time.monotonic()
    with pytest.raises(ExecutionError, match=r"09_demo\.ipynb: cell 2 under “Exercise 1 — wait "
                       r"\(1 point\)”: CellTimeoutError"):
        execute_notebook(path, timeout=2)
    assert time.monotonic() - start < 20 and path.read_bytes() == before
