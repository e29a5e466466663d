"""Fixtures of the browser test: JupyterLab in its own process group, headless Chromium.

The browser test is off unless ``VISLAM_BROWSER=1``: a plain ``pytest`` run never starts a
browser. When it is on and Chromium or Playwright is missing, the test fails (it does not skip).

Environment variables (all optional except the switch):
    VISLAM_BROWSER=1               run the browser test
    VISLAM_CHROMIUM                Chromium executable (default /usr/bin/chromium)
    VISLAM_BROWSER_ROOT            folder JupyterLab serves, with notebooks/ (default: the project)
    VISLAM_BROWSER_ARTIFACTS       where screenshots go (default: ci-artifacts/browser)
    VISLAM_BROWSER_RUN_TIMEOUT     seconds allowed for Run All Cells in one lesson (default 600)
    VISLAM_BROWSER_LAB_ARGS        extra arguments for `jupyter lab` (e.g. --debug)
"""

from __future__ import annotations

import json
import os
import secrets
import shlex
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from dataclasses import dataclass
from pathlib import Path

import pytest

PROJECT = Path(__file__).resolve().parents[2]
ROOT = Path(os.environ.get("VISLAM_BROWSER_ROOT", PROJECT)).resolve()
ARTIFACTS = Path(os.environ.get("VISLAM_BROWSER_ARTIFACTS", PROJECT / "ci-artifacts" / "browser"))
CHROMIUM = os.environ.get("VISLAM_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]
SERVER_START_TIMEOUT = 60.0  # s

# JupyterLab user settings for the test server, written to a temporary settings folder:
# no "notified about official Jupyter news?" toast over the screenshots, no autosave (the
# browser run must never write its outputs into the lesson files), every cell in the DOM.
LAB_SETTINGS = {
    "@jupyterlab/apputils-extension/notification": {"fetchNews": "false", "checkForUpdates": False},
    "@jupyterlab/docmanager-extension/plugin": {"autosave": False},
    "@jupyterlab/notebook-extension/tracker": {"windowingMode": "none"},
}


def browser_enabled() -> bool:
    return os.environ.get("VISLAM_BROWSER", "").strip().lower() in {"1", "true", "yes", "on"}


def _playwright_problem() -> str | None:
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError as exc:
        return f"Playwright for Python is not installed ({exc}); `pip install playwright`"
    return None


def _chromium_problem() -> str | None:
    path = shutil.which(CHROMIUM)
    if path is None:
        return (f"Chromium was not found at {CHROMIUM}; install Debian's package: "
                "`apt-get update && apt-get install -y chromium` (never `playwright install`)")
    try:
        res = subprocess.run([path, "--version"], capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return f"{path} --version did not run: {exc}"
    if res.returncode != 0:
        return f"{path} --version exited {res.returncode}: {res.stderr.strip()[-500:]}"
    return None


@pytest.fixture(scope="session")
def browser_requirements():
    """Skip unless VISLAM_BROWSER=1; fail when it is set but Chromium or Playwright is missing."""
    problems = [p for p in (_playwright_problem(), _chromium_problem()) if p]
    if not browser_enabled():
        state = "; ".join(problems) if problems else "Chromium and Playwright are present"
        pytest.skip(f"browser test is off: set VISLAM_BROWSER=1 to run it ({state})")
    if problems:
        pytest.fail("VISLAM_BROWSER=1 but the browser test cannot run: " + "; ".join(problems),
                    pytrace=False)


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _tail(path: Path, n: int = 40) -> str:
    try:
        lines = path.read_text(encoding="utf-8", errors="replace").splitlines()
    except OSError as exc:
        return f"(no log: {exc})"
    return "\n".join(lines[-n:])


def _descendants(pid: int) -> list[int]:
    """Pids of every live descendant of ``pid`` (kernels run in sessions of their own)."""
    children: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        children.setdefault(ppid, []).append(int(entry.name))
    out, todo = [], [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            out.append(child)
            todo.append(child)
    return out


def _cmdline(pid: int) -> str:
    try:
        raw = Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return ""
    return raw.replace(b"\0", b" ").decode(errors="replace")


@dataclass
class LabServer:
    """A running JupyterLab: ``url`` without token, ``root`` the folder it serves."""

    url: str
    token: str
    root: Path
    log: Path
    proc: subprocess.Popen

    def lab_url(self, relpath: str, workspace: str) -> str:
        return f"{self.url}/lab/workspaces/{workspace}/tree/{relpath}?reset&token={self.token}"

    def log_tail(self, n: int = 40) -> str:
        return _tail(self.log, n)

    def _api(self, method: str, path: str):
        req = urllib.request.Request(f"{self.url}{path}", method=method,
                                     headers={"Authorization": f"token {self.token}"})
        with urllib.request.urlopen(req, timeout=10) as resp:  # noqa: S310 (loopback only)
            body = resp.read()
        return json.loads(body) if body else None

    def shut_down_kernels(self, relpath: str) -> None:
        """End the kernel sessions of one notebook (a closed page leaves its kernel running)."""
        try:
            for session in self._api("GET", "/api/sessions") or []:
                if session.get("path") == relpath:
                    self._api("DELETE", f"/api/sessions/{session['id']}")
        except (urllib.error.URLError, OSError, ValueError):
            pass  # the server finalizer ends every kernel anyway


def _get(url: str, timeout: float = 5.0) -> int:
    with urllib.request.urlopen(url, timeout=timeout) as resp:  # noqa: S310 (loopback only)
        return resp.status


def _stop(server: LabServer) -> None:
    """Shut JupyterLab and its kernels down: REST shutdown, then TERM/KILL the process group."""
    proc = server.proc
    kids = _descendants(proc.pid) if proc.poll() is None else []
    if proc.poll() is None:
        req = urllib.request.Request(f"{server.url}/api/shutdown?token={server.token}",
                                     method="POST", data=b"")
        try:
            urllib.request.urlopen(req, timeout=5).close()  # noqa: S310 (loopback only)
        except (urllib.error.URLError, OSError):
            pass
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            pass
    for sig, wait in ((signal.SIGTERM, 5), (signal.SIGKILL, 5)):
        if proc.poll() is not None:
            break
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            break
        try:
            proc.wait(timeout=wait)
        except subprocess.TimeoutExpired:
            pass
    for pid in kids:  # kernels left behind (they have their own session)
        if "ipykernel" in _cmdline(pid):
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass


@pytest.fixture(scope="session")
def lab_server(browser_requirements, tmp_path_factory):
    """JupyterLab of this environment on 127.0.0.1 with a token, isolated Jupyter dirs."""
    tmp = tmp_path_factory.mktemp("jupyter")
    dirs = {name: tmp / name for name in ("config", "data", "runtime", "settings", "workspaces",
                                          "checkpoints")}
    for d in dirs.values():
        d.mkdir()
    for plugin, values in LAB_SETTINGS.items():
        f = dirs["settings"] / f"{plugin}.jupyterlab-settings"
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_text(json.dumps(values), encoding="utf-8")
    env = dict(os.environ)
    env.pop("MPLBACKEND", None)  # the kernels must keep inline figures
    env.update(
        JUPYTER_CONFIG_DIR=str(dirs["config"]),  # the environment's own config still applies
        JUPYTER_DATA_DIR=str(dirs["data"]),  # sys.prefix/share/jupyter (labextensions) still used
        JUPYTER_RUNTIME_DIR=str(dirs["runtime"]),
        JUPYTERLAB_SETTINGS_DIR=str(dirs["settings"]),
        JUPYTERLAB_WORKSPACES_DIR=str(dirs["workspaces"]),
    )
    token = secrets.token_hex(16)
    port = _free_port()
    cmd = [
        sys.executable, "-m", "jupyter", "lab", "--no-browser", "--allow-root",
        f"--ServerApp.token={token}", f"--port={port}", "--ServerApp.port_retries=0",
        "--ServerApp.ip=127.0.0.1", f"--ServerApp.root_dir={ROOT}",
        "--LabApp.news_url=None", "--LabApp.check_for_updates_class=jupyterlab.NeverCheckForUpdate",
        f"--FileCheckpoints.checkpoint_dir={dirs['checkpoints']}",
        # Safety net should this pytest process die without its finalizers: idle kernels are
        # culled after 15 min, and the server then stops itself after 20 min with nothing to do.
        "--MappingKernelManager.cull_idle_timeout=900", "--MappingKernelManager.cull_interval=60",
        "--ServerApp.shutdown_no_activity_timeout=1200",
        *shlex.split(os.environ.get("VISLAM_BROWSER_LAB_ARGS", "")),
    ]
    log = tmp / "jupyterlab.log"
    with open(log, "wb") as logf:
        proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=logf, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, start_new_session=True)
    server = LabServer(f"http://127.0.0.1:{port}", token, ROOT, log, proc)
    try:
        deadline = time.monotonic() + SERVER_START_TIMEOUT
        while True:
            if proc.poll() is not None:
                pytest.fail(f"JupyterLab did not start: `{' '.join(cmd[:4])} ...` exited with code "
                            f"{proc.returncode}. Last lines of its log ({log}):\n"
                            f"{server.log_tail()}", pytrace=False)
            try:
                if _get(f"{server.url}/api/status?token={token}") == 200:
                    break
            except (urllib.error.URLError, OSError):
                pass
            if time.monotonic() > deadline:
                pytest.fail(f"JupyterLab did not answer on {server.url} within "
                            f"{SERVER_START_TIMEOUT:.0f} s. Last lines of its log ({log}):\n"
                            f"{server.log_tail()}", pytrace=False)
            time.sleep(0.5)
        yield server
    finally:
        _stop(server)


@pytest.fixture(scope="session")
def browser(browser_requirements):
    """Headless Debian Chromium driven by Playwright (no browser download)."""
    from playwright.sync_api import sync_playwright

    pw = sync_playwright().start()
    try:
        b = pw.chromium.launch(executable_path=shutil.which(CHROMIUM), args=CHROMIUM_ARGS,
                               headless=True, timeout=60_000)
    except Exception as exc:
        pw.stop()
        pytest.fail(f"Chromium ({CHROMIUM}) did not start under Playwright: {exc}", pytrace=False)
    try:
        yield b
    finally:
        try:
            b.close()
        finally:
            pw.stop()


def lessons() -> list[Path]:
    """The lesson notebooks served: ROOT/notebooks/*.ipynb, sorted."""
    return sorted((ROOT / "notebooks").glob("*.ipynb"))


def pytest_generate_tests(metafunc):
    if "lesson" in metafunc.fixturenames:
        found = lessons()
        metafunc.parametrize("lesson", found, ids=[p.stem for p in found])


@pytest.fixture(scope="session")
def lesson_paths() -> list[Path]:
    return lessons()


@pytest.fixture(scope="session")
def artifacts_dir() -> Path:
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    return ARTIFACTS
