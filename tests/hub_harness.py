"""What the hub tests need: a hub installation, throwaway Unix users, a running hub, a student's
browser session and a kernel driven over its websocket.

Everything lives in one folder under /tmp (made readable by the throwaway users, which the
pytest folder under /tmp/pytest-of-root is not), and is removed at the end with the users,
their group and every process the hub started as them.
"""

from __future__ import annotations

import json
import os
import pwd
import re
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import time
import uuid
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "hub"))
from sizing import PER_STUDENT  # noqa: E402
#: An installed hub to reuse (``make hub-install HUB_PREFIX=...``), instead of one made in the
#: test's folder (about a minute).
PREFIX_ENV = "HANDSON_HUB_PREFIX"


def install(prefix: Path) -> Path:
    """``make hub-install`` into ``prefix`` (or the installation ``$HANDSON_HUB_PREFIX``)."""
    given = os.environ.get(PREFIX_ENV)
    if given and (Path(given) / ".installed").exists():
        return Path(given)
    r = subprocess.run(["make", "--no-print-directory", "hub-install", f"HUB_PREFIX={prefix}"],
                       cwd=REPO, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    return prefix


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Users:
    """Throwaway Unix users (homes in ``root``) in throwaway groups; :meth:`remove` deletes
    them, their homes and their processes."""

    def __init__(self, root: Path):
        self.root = root
        self.tag = "ht" + secrets.token_hex(3)
        self.names: list[str] = []
        self.groups: list[str] = []
        self.passwords: dict[str, str] = {}

    def group(self, role: str) -> str:
        name = f"{self.tag}-{role}"
        subprocess.run(["groupadd", name], check=True)
        self.groups.append(name)
        return name

    def add(self, who: str, group: str) -> str:
        name = f"{self.tag}{who}"
        home = self.root / "home" / name
        home.parent.mkdir(exist_ok=True, mode=0o755)
        subprocess.run(["useradd", "--create-home", "--home-dir", str(home), "--gid", group,
                        "--shell", "/bin/sh", name], check=True)
        self.names.append(name)
        password = secrets.token_urlsafe(12)
        subprocess.run(["chpasswd"], input=f"{name}:{password}\n", text=True, check=True)
        self.passwords[name] = password
        return name

    def processes(self) -> list[int]:
        uids = set()
        for name in self.names:
            try:
                uids.add(pwd.getpwnam(name).pw_uid)
            except KeyError:
                pass
        found = []
        for d in Path("/proc").iterdir():
            if d.name.isdigit():
                try:
                    if d.stat().st_uid in uids:
                        found.append(int(d.name))
                except OSError:
                    pass
        return found

    def remove(self) -> None:
        for pid in self.processes():
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        for name in self.names:
            subprocess.run(["userdel", "--remove", name], capture_output=True)
        for group in self.groups:
            subprocess.run(["groupdel", group], capture_output=True)


class Hub:
    """``jupyterhub -f hub/jupyterhub_config.py`` from ``prefix``, on free loopback ports, its
    state and exchange in ``root``."""

    def __init__(self, prefix: Path, root: Path, students: str, instructors: str):
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.state = root / "state"
        self.exchange = root / "exchange"
        self.log = root / "hub.log"
        env = {"PATH": "/usr/bin:/bin", "LANG": "C.UTF-8",
               "HANDSON_HUB_PORT": str(self.port),
               "HANDSON_HUB_API_PORT": str(free_port()),
               "HANDSON_HUB_PROXY_API_PORT": str(free_port()),
               "HANDSON_HUB_STATE": str(self.state),
               "HANDSON_HUB_EXCHANGE": str(self.exchange),
               "HANDSON_HUB_STUDENTS": students, "HANDSON_HUB_INSTRUCTORS": instructors}
        with open(self.log, "wb") as log:
            self.proc = subprocess.Popen(
                [str(prefix / "venv" / "bin" / "jupyterhub"), "-f",
                 str(REPO / "hub" / "jupyterhub_config.py")],
                cwd=root, env=env, stdout=log, stderr=subprocess.STDOUT,
                start_new_session=True)
        self.wait_up()

    def wait_up(self, timeout: float = 60) -> None:
        import requests

        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if self.proc.poll() is not None:
                raise AssertionError("the hub stopped:\n" + self.log.read_text()[-3000:])
            try:
                if requests.get(self.url + "/hub/api", timeout=2).ok:
                    return
            except requests.ConnectionError:
                pass
            time.sleep(0.3)
        raise AssertionError("the hub did not come up:\n" + self.log.read_text()[-3000:])

    def tail(self) -> str:
        return self.log.read_text(errors="replace")[-4000:]

    def stop(self) -> None:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGTERM)  # the hub stops the servers and proxy
            try:
                self.proc.wait(30)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(10)
        pid_file = self.state / "jupyterhub-proxy.pid"
        if pid_file.exists():
            try:
                os.kill(int(pid_file.read_text()), signal.SIGKILL)
            except (ValueError, ProcessLookupError):
                pass


class Browser:
    """A student at the login form, then at their own server, as a browser does it (cookies,
    the XSRF token), with ``requests``."""

    def __init__(self, hub: Hub, name: str, password: str):
        import requests

        self.hub, self.name = hub, name
        self.s = requests.Session()
        form = self.s.get(hub.url + "/hub/login", timeout=10)
        xsrf = re.search(r'name="_xsrf" value="([^"]+)"', form.text)
        assert xsrf, form.text[:2000]
        r = self.s.post(hub.url + "/hub/login", timeout=30,
                        data={"username": name, "password": password, "_xsrf": xsrf.group(1)})
        assert r.ok and "/hub/login" not in r.url, (r.status_code, r.url, hub.tail())
        self.base = f"{hub.url}/user/{name}"

    def spawn(self, timeout: float = 120) -> str:
        """Start the server and open JupyterLab; returns the URL JupyterLab opened at."""
        end = time.monotonic() + timeout
        r = self.s.get(self.hub.url + "/hub/spawn", timeout=60)
        while time.monotonic() < end:
            r = self.s.get(self.base + "/lab", timeout=30)
            if r.ok and "/lab" in r.url and "jupyter-config-data" in r.text:
                return r.url
            if "Spawn failed" in r.text or "spawn failed" in r.text:
                break
            time.sleep(0.5)
        raise AssertionError(f"{self.name}'s server did not start: {r.status_code} {r.url}\n"
                             + self.hub.tail())

    def api(self, method: str, path: str, **kw):
        xsrf = self.s.cookies.get("_xsrf", path=f"/user/{self.name}/") or \
            self.s.cookies.get("_xsrf")
        headers = {"X-XSRFToken": xsrf} if xsrf else {}
        return self.s.request(method, self.base + path, headers=headers, timeout=60, **kw)

    def kernel(self, notebook: str) -> "Kernel":
        r = self.api("POST", "/api/sessions", json={"path": notebook, "type": "notebook",
                                                     "kernel": {"name": "python3"}})
        assert r.status_code == 201, (r.status_code, r.text)
        return Kernel(self, r.json()["kernel"]["id"])


class Kernel:
    """A kernel of a student's server, over its websocket (Jupyter's messaging protocol)."""

    def __init__(self, browser: Browser, kernel_id: str):
        import websocket

        self.session = uuid.uuid4().hex
        url = browser.base.replace("http://", "ws://") + f"/api/kernels/{kernel_id}/channels"
        cookies = "; ".join(f"{c.name}={c.value}" for c in browser.s.cookies)
        xsrf = browser.s.cookies.get("_xsrf", path=f"/user/{browser.name}/")
        self.ws = websocket.create_connection(
            url + (f"?_xsrf={xsrf}" if xsrf else ""), cookie=cookies, timeout=120,
            origin=browser.hub.url)
        self.user, self.browser, self.id = browser.name, browser, kernel_id

    def run(self, code: str) -> dict:
        """Execute ``code``; ``{"status", "stdout", "error"}`` once its reply has come."""
        msg_id = uuid.uuid4().hex
        self.ws.send(json.dumps({
            "header": {"msg_id": msg_id, "username": self.user, "session": self.session,
                       "msg_type": "execute_request", "version": "5.3"},
            "parent_header": {}, "metadata": {}, "channel": "shell",
            "content": {"code": code, "silent": False, "store_history": False,
                        "user_expressions": {}, "allow_stdin": False, "stop_on_error": True}}))
        out = {"stdout": "", "error": ""}
        idle = False
        while not (idle and "status" in out):  # the reply (shell) and the outputs (iopub)
            msg = json.loads(self.ws.recv())
            if msg.get("parent_header", {}).get("msg_id") != msg_id:
                continue
            kind, content = msg["msg_type"], msg["content"]
            if kind == "stream" and content.get("name") == "stdout":
                out["stdout"] += content["text"]
            elif kind == "error":
                out["error"] = f"{content['ename']}: {content['evalue']}"
            elif kind == "execute_reply":
                out["status"] = content["status"]
            elif kind == "status" and content.get("execution_state") == "idle":
                idle = True
        return out

    def close(self) -> None:
        """Close the websocket and shut the kernel down."""
        self.ws.close()
        self.browser.api("DELETE", f"/api/kernels/{self.id}")


def _running_in(root: Path) -> list[str]:
    """The processes (``pid: command``) that run from ``root`` or in it: their program, their
    arguments or their working folder there (the hub, its proxy and services)."""
    found, inside = [], str(root) + "/"
    for d in Path("/proc").iterdir():
        if not d.name.isdigit() or int(d.name) == os.getpid():
            continue
        try:
            cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            where = [os.readlink(d / "cwd") + "/", os.readlink(d / "exe"), cmd]
        except OSError:
            continue
        if any(inside in w for w in where):
            found.append(f"{d.name}: {cmd.strip()[:200]}")
    return found


def left_behind(root: Path, users: Users, wait: float = 10) -> list[str]:
    """What the test left outside its folder ``root`` once the hub has stopped: processes of
    the test's users or running from ``root`` (waited for up to ``wait`` s, as the servers stop
    their kernels), and files of the test's users in the machine's temporary folders."""
    end = time.monotonic() + wait
    while True:
        running = [f"{pid}: a process of a test user" for pid in users.processes()]
        running += _running_in(root)
        if not running or time.monotonic() > end:
            break
        time.sleep(0.2)
    uids = {pwd.getpwnam(n).pw_uid for n in users.names}
    files = []
    for tmp in ("/tmp", "/var/tmp", "/dev/shm"):
        try:
            entries = list(Path(tmp).iterdir())
        except OSError:
            continue
        for p in entries:
            try:
                if p.lstat().st_uid in uids:
                    files.append(f"{p}: a file of a test user")
            except OSError:
                pass
    return running + files


def remove_tree(root: Path) -> None:
    shutil.rmtree(root, ignore_errors=True)

