"""The README's "open a chapter in JupyterLab", as a reader does it, through the server's own API.

`./dev lab` runs `jupyter lab --notebook-dir=notebooks`. This test starts that server from the
environment, opens a chapter's py:percent file as a notebook through the contents API (jupytext's
pairing, what "Open With > Notebook" asks for), starts a kernel for it as JupyterLab does (a
session on that path), runs its first code cells over the kernel's websocket, and shuts the server
down through its API.
"""

import json
import os
import socket
import subprocess
import sys
import time
import uuid
from pathlib import Path

import jupytext
import pytest
import requests

ROOT = Path(__file__).resolve().parents[1]
CHAPTER = "01_data_collection.py"
FIRST_CELLS = 3  # the parameters, the imports, the three arms loaded: nothing is collected yet


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture()
def lab(tmp_path):
    port, token = _free_port(), uuid.uuid4().hex
    jupyter = Path(sys.executable).with_name("jupyter")
    proc = subprocess.Popen(
        [
            str(jupyter),
            "lab",
            "--no-browser",
            f"--port={port}",
            "--ip=127.0.0.1",
            f"--IdentityProvider.token={token}",
            f"--notebook-dir={ROOT / 'notebooks'}",
            "--ServerApp.open_browser=False",
            "--allow-root",  # CI containers run as root; harmless otherwise
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        env={**os.environ, "JUPYTER_RUNTIME_DIR": str(tmp_path / "runtime")},
    )
    base = f"http://127.0.0.1:{port}"
    headers = {"Authorization": f"token {token}"}
    deadline = time.monotonic() + 90
    while True:
        try:
            if requests.get(f"{base}/api/status", headers=headers, timeout=2).ok:
                break
        except requests.ConnectionError:
            pass
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            pytest.fail(f"jupyter lab did not start:\n{proc.stdout.read().decode(errors='replace')[-3000:]}")
        time.sleep(0.5)
    try:
        yield base, headers, port, token, proc
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def _execute(ws, session: str, code: str, timeout_s: float = 120) -> tuple[str, list[dict]]:
    msg_id = uuid.uuid4().hex
    ws.send(
        json.dumps(
            {
                "header": {
                    "msg_id": msg_id,
                    "msg_type": "execute_request",
                    "session": session,
                    "username": "test",
                    "version": "5.3",
                },
                "parent_header": {},
                "metadata": {},
                "content": {"code": code, "silent": False, "store_history": True, "allow_stdin": False},
                "channel": "shell",
            }
        )
    )
    # the reply (shell) and the outputs (iopub) travel on different channels, in no fixed order: the
    # cell is done when both its reply came and the kernel said it is idle again after it
    outputs, status, idle, deadline = [], None, False, time.monotonic() + timeout_s
    while time.monotonic() < deadline and not (status and idle):
        msg = json.loads(ws.recv())
        if msg.get("parent_header", {}).get("msg_id") != msg_id:
            continue
        if msg["channel"] == "iopub" and msg["msg_type"] in ("stream", "error", "execute_result", "display_data"):
            outputs.append({"type": msg["msg_type"], **msg["content"]})
        elif msg["channel"] == "iopub" and msg["msg_type"] == "status" and msg["content"]["execution_state"] == "idle":
            idle = True
        elif msg["channel"] == "shell" and msg["msg_type"] == "execute_reply":
            status = msg["content"]["status"]
    if not (status and idle):
        raise TimeoutError(f"no reply within {timeout_s} s to {code[:80]!r}")
    return status, outputs


def test_a_chapter_opens_as_a_notebook_runs_its_first_cells_and_the_server_shuts_down(lab):
    import websocket

    base, headers, port, token, proc = lab
    model = requests.get(f"{base}/api/contents/{CHAPTER}", params={"type": "notebook", "content": 1}, headers=headers, timeout=30)
    assert model.ok, model.text
    nb = model.json()
    assert nb["type"] == "notebook" and nb["format"] == "json"
    cells = nb["content"]["cells"]
    expected = jupytext.read(ROOT / "notebooks" / CHAPTER).cells
    assert [c["source"] for c in cells] == [c.source for c in expected]  # the pairing: the .py's cells, as the .ipynb has them
    code = [c for c in cells if c["cell_type"] == "code"]
    assert "parameters" in code[0]["metadata"].get("tags", [])

    session = requests.post(
        f"{base}/api/sessions",
        json={"path": CHAPTER, "type": "notebook", "name": CHAPTER, "kernel": {"name": "python3"}},
        headers=headers,
        timeout=60,
    )
    assert session.ok, session.text
    kernel_id = session.json()["kernel"]["id"]
    ws = websocket.create_connection(f"ws://127.0.0.1:{port}/api/kernels/{kernel_id}/channels?token={token}", timeout=120)
    try:
        for cell in code[:FIRST_CELLS]:
            status, outputs = _execute(ws, uuid.uuid4().hex, cell["source"])
            errors = [o for o in outputs if o["type"] == "error"]
            assert status == "ok" and not errors, f"{cell['source'][:200]}\n{errors}"
        status, outputs = _execute(ws, uuid.uuid4().hex, "import os; print(os.getcwd()); print(profile)")
        text = "".join(o.get("text", "") for o in outputs)
        assert status == "ok" and text.split() == [str(ROOT / "notebooks"), "book"]  # the kernel runs beside the chapter
    finally:
        ws.close()
    assert requests.delete(f"{base}/api/kernels/{kernel_id}", headers=headers, timeout=30).status_code == 204
    assert requests.post(f"{base}/api/shutdown", headers=headers, timeout=30).ok
    assert proc.wait(timeout=60) == 0
