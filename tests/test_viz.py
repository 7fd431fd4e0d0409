"""The Meshcat replay of a processed folder."""

import base64
import re

import numpy as np
import pytest

from drakecap.app.cli import main
from drakecap.io.kinematics_file import write_kinematics
from drakecap.io.opensim_files import R_GW, MarkerData, read_trc, write_trc
from drakecap.models.plant import build_plant
from helpers import synthetic_motion


@pytest.fixture(scope="module")
def processed(generic, tmp_path_factory):
    """An OUT/ folder as drakecap process leaves it after ik: the model, its motion, markers."""
    out = tmp_path_factory.mktemp("out")
    generic.save(out / "ik" / "model")
    motion = synthetic_motion(generic, 12)
    write_kinematics(out / "ik" / "kinematics.mot", generic, np.arange(12) / 30, motion)
    sp = build_plant(generic)
    names = [m.name for m in generic.markers[:5]]
    (out / "refine").mkdir()
    write_trc(out / "refine" / "markers.trc",
              MarkerData(np.arange(12) / 30, names, sp.marker_positions(motion, names), 30.0))
    return out


def test_export_html_writes_one_self_contained_file(processed, tmp_path, capsys):
    html = tmp_path / "viz.html"
    assert main(["export-html", str(processed), str(html)]) == 0
    text = html.read_text()
    assert "<html" in text.lower()
    # The scene travels inside the page as base64 Meshcat commands; nothing is fetched from a server.
    fetched = re.findall(r'fetch\("([^"]*)"\)', text)
    assert fetched and all(url.startswith("data:") for url in fetched)
    commands = b"".join(base64.b64decode(url.split(",", 1)[1]) for url in fetched)
    assert b"/drakecap/markers/" in commands and b"/drakecap/floor" in commands
    assert b"set_animation" in commands
    assert "replay written" in capsys.readouterr().out
    # A legend of what is drawn: this folder has IK and markers, no forces or muscles.
    legend = text[text.rindex("drakecap replay"):]
    assert "inverse kinematics of the video" in legend and "virtual markers" in legend
    assert "ground reaction force" not in legend and "muscle activation" not in legend


def test_each_camera_is_drawn_where_the_refinement_put_it(processed, tmp_path):
    """Two cameras of a refined.npz, each a pyramid of lines from its centre (-R_CW^T p_CW)."""
    import shutil

    out = tmp_path / "out"
    shutil.copytree(processed, out)
    R = np.stack([np.eye(3), np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])])
    centres = np.array([[0.0, 0.0, -4.0], [-3.0, 0.5, 1.2]])
    K = np.array([[1400.0, 0, 540], [0, 1400.0, 960], [0, 0, 1]])
    np.savez(out / "refine" / "refined.npz", R_CW=R, p_CW=-np.einsum("vij,vj->vi", R, centres),
             K=np.stack([K, K]))
    assert main(["export-html", str(out), str(tmp_path / "viz.html")]) == 0
    assert "the cameras, 0.4 m deep" in (tmp_path / "viz.html").read_text()
    drawn = {c["path"]: c for c in _commands(tmp_path / "viz.html") if "/drakecap/cameras/" in str(c.get("path"))}
    assert sorted(drawn) == ["/drakecap/cameras/1", "/drakecap/cameras/2"]
    for v, path in enumerate(sorted(drawn)):
        vertices = np.frombuffer(drawn[path]["object"]["geometries"][0]["data"]["attributes"]["position"]["array"].data,
                                 np.float32).reshape(-1, 3)
        # The first four segments start at the camera's centre.
        np.testing.assert_allclose(vertices[0], centres[v], atol=1e-5)
        depth = (vertices[1] - centres[v]) @ R[v][2]
        assert depth == pytest.approx(0.4, abs=1e-5)


def _commands(html_path) -> list[dict]:
    """The Meshcat commands a static export carries (base64 msgpack in data: URLs)."""
    import msgpack

    urls = re.findall(r'fetch\("([^"]*)"\)', html_path.read_text())
    return [msgpack.unpackb(base64.b64decode(url.split(",", 1)[1]), strict_map_key=False) for url in urls]


def test_markers_replay_at_the_clip_time_of_a_simulated_window(processed, generic, tmp_path):
    """The simulation covers a window of the clip (here frames 6-11): the animation starts at
    the window, and each marker shows where it was at that time of the clip, not at the
    clip's start."""
    import shutil

    folder = tmp_path / "out"
    shutil.copytree(processed, folder)
    times = np.arange(12) / 30
    motion = synthetic_motion(generic, 12)
    (folder / "dynamics").mkdir()
    write_kinematics(folder / "dynamics" / "kinematics_sim.mot", generic, times[6:], motion[6:])
    html = tmp_path / "viz.html"
    assert main(["export-html", str(folder), str(html)]) == 0
    markers = read_trc(folder / "refine" / "markers.trc")
    animation = next(c for c in _commands(html) if c["type"] == "set_animation")["animations"]
    for j, name in enumerate(markers.names):
        track = next(a for a in animation if a["path"] == f"/drakecap/markers/{name}")["clip"]["tracks"]
        keys = next(t for t in track if t["name"] == ".position")["keys"]
        assert len(keys) == 6
        np.testing.assert_allclose(keys[0]["value"], R_GW.T @ markers.p_GM[6, j], atol=1e-9)
        np.testing.assert_allclose(keys[-1]["value"], R_GW.T @ markers.p_GM[11, j], atol=1e-9)


def test_view_of_a_folder_without_results_is_one_line(tmp_path, capsys):
    assert main(["export-html", str(tmp_path), str(tmp_path / "x.html")]) == 2
    assert "run drakecap process first" in capsys.readouterr().err


def _screenshots(chromium, page, workdir, timeout_s):
    """PNG screenshots of `page` as headless Chromium draws it, one about every half second
    until `timeout_s`, taken over Chromium's DevTools pipe (fds 3 and 4, NUL-framed JSON).

    Not `--screenshot` with a virtual-time budget: seen here, that Chromium now and then hangs
    without writing one."""
    import base64
    import json
    import os
    import select
    import signal
    import subprocess
    import time

    to_browser, commands = os.pipe()
    replies, from_browser = os.pipe()

    def pipe_on_fds_3_and_4():
        os.dup2(to_browser, 3)
        os.dup2(from_browser, 4)

    # On this closed network Chromium's background connections are refused or hang, and a
    # shared profile or /dev/shm left by another Chromium can block a new one.
    command = [chromium, "--headless=new", "--no-sandbox", "--use-gl=swiftshader", "--enable-unsafe-swiftshader",
               "--disable-dev-shm-usage", "--no-first-run", "--disable-background-networking",
               "--disable-component-update", "--disable-sync", "--disable-breakpad", "--window-size=900,700",
               "--remote-debugging-pipe", f"--user-data-dir={workdir / 'profile'}", page.as_uri()]
    # Chromium's helpers outlive it and keep inherited pipes open: its output goes to a file,
    # and its whole process group goes at the end.
    with open(workdir / "chromium.log", "wb") as log:
        browser = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=log, start_new_session=True,
                                   preexec_fn=pipe_on_fds_3_and_4, pass_fds=(3, 4))
    os.close(to_browser)
    os.close(from_browser)
    deadline = time.monotonic() + timeout_s
    received = b""
    next_id = 0

    def call(method, session_id=None, **params):
        nonlocal received, next_id
        next_id += 1
        message = {"id": next_id, "method": method, "params": params}
        if session_id:
            message["sessionId"] = session_id
        os.write(commands, json.dumps(message).encode() + b"\0")
        while True:
            while b"\0" not in received:
                ready, _, _ = select.select([replies], [], [], max(0.0, deadline - time.monotonic()))
                chunk = os.read(replies, 1 << 20) if ready else b""
                if not chunk:
                    raise ConnectionError(f"Chromium gave no reply to {method}")
                received += chunk
            reply, received = received.split(b"\0", 1)
            reply = json.loads(reply)
            if reply.get("id") == next_id:  # anything else is an event
                return reply["result"]

    try:
        page_target = next(t for t in call("Target.getTargets")["targetInfos"] if t["type"] == "page")
        session_id = call("Target.attachToTarget", targetId=page_target["targetId"], flatten=True)["sessionId"]
        while time.monotonic() < deadline:
            yield base64.b64decode(call("Page.captureScreenshot", session_id, format="png")["data"])
            time.sleep(0.5)
    finally:
        try:
            os.killpg(browser.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        browser.wait()
        os.close(commands)
        os.close(replies)


def test_the_skeleton_is_drawn_in_a_real_browser(processed, tmp_path):
    """Headless Chromium loads the exported page; within a minute a screenshot shows the
    skeleton's bone colour (warm beige, where floor and sky are grey) and the green contact
    spheres."""
    import shutil

    import cv2

    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        pytest.skip("Chromium not installed (Debian package chromium; .ci/run installs it)")
    html = tmp_path / "viz.html"
    assert main(["export-html", str(processed), str(html)]) == 0
    bone = spheres = None
    try:
        for png in _screenshots(chromium, html, tmp_path, timeout_s=60):
            image = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)[:, :, ::-1].astype(int)
            r, g, b = image[..., 0], image[..., 1], image[..., 2]
            bone = int(((r > b + 12) & (r > 120)).sum())
            spheres = int(((g > r + 30) & (g > b + 20)).sum())
            if bone > 100 and spheres > 10:
                break
    except ConnectionError as stuck:
        if bone is None:
            pytest.skip(f"this Chromium gives no screenshot: {stuck}; it printed: "
                        f"{(tmp_path / 'chromium.log').read_text(errors='replace')[-500:]}")
        raise
    assert bone is not None and bone > 100 and spheres > 10, f"last screenshot: {bone} bone, {spheres} sphere pixels"


def test_view_serves_the_replay_on_localhost_only(processed):
    """`drakecap view` prints a 127.0.0.1 URL that serves Meshcat, and stops on Ctrl-C."""
    import signal
    import subprocess
    import sys
    import urllib.request

    server = subprocess.Popen([sys.executable, "-u", "-m", "drakecap.app.cli", "view", str(processed)],
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=processed)
    try:
        line = next(line for line in server.stdout if line.startswith("drakecap view:"))
        url = re.search(r"http://[^ ]+", line).group(0)
        assert url.startswith("http://127.0.0.1:") or url.startswith("http://localhost:")
        with urllib.request.urlopen(url, timeout=10) as response:
            assert response.status == 200 and b"meshcat" in response.read().lower()
    finally:
        server.send_signal(signal.SIGINT)
        server.wait(timeout=30)


def test_export_to_a_folder_or_nowhere_is_one_line_and_writes_nothing(processed, tmp_path, capsys):
    (tmp_path / "taken").mkdir()
    for target, message in ((tmp_path / "taken", "is a folder"), (tmp_path / "missing" / "v.html", "no such folder")):
        assert main(["export-html", str(processed), str(target)]) == 2
        error = capsys.readouterr().err.strip()
        assert message in error and len(error.splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["taken"]
    assert not list((tmp_path / "taken").iterdir())


def test_view_refuses_a_port_it_cannot_have_in_one_line(processed, capsys):
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        for bad, message in ((port, "in use"), (-1, "give 1-65535"), (70000, "give 1-65535")):
            assert main(["view", str(processed), "--port", str(bad)]) == 2
            error = capsys.readouterr()
            assert message in error.err and len(error.err.strip().splitlines()) == 1
            assert "Meshcat" not in error.out + error.err


def test_muscles_replay_coloured_by_their_activation(processed, generic, tmp_path):
    """With muscles/activations.sto beside a simulated window, each muscle's path is drawn,
    every segment shown in its activation's colour band only."""
    import shutil

    from drakecap.io.opensim_files import TimeSeries, write_storage
    from drakecap.viz import ACTIVATION_BANDS, ACTIVATION_COLOURS, MUSCLE_KEYS_PER_S

    folder = tmp_path / "out"
    shutil.copytree(processed, folder)
    times = np.arange(12) / 30
    motion = synthetic_motion(generic, 12)
    (folder / "dynamics").mkdir()
    write_kinematics(folder / "dynamics" / "kinematics_sim.mot", generic, times, motion)
    names = [m.name for m in generic.muscles]
    activations = np.full((12, len(names)), 0.05)
    activations[:, names.index("soleus_r")] = np.linspace(0.05, 0.9, 12)       # rises through every band
    (folder / "muscles").mkdir()
    write_storage(folder / "muscles" / "activations.sto", TimeSeries(times, names, activations))
    html = tmp_path / "viz.html"
    assert main(["export-html", str(folder), str(html)]) == 0
    commands = _commands(html)
    objects = {c["path"] for c in commands if c["type"] == "set_object"}
    assert {f"/drakecap/muscles/soleus_r/0/{band}" for band in range(len(ACTIVATION_COLOURS))} <= objects
    animation = {a["path"]: a["clip"]["tracks"]
                 for a in next(c for c in commands if c["type"] == "set_animation")["animations"]}

    def shown(path):
        keys = next(t for t in animation[path] if t["name"] == ".visible")["keys"]
        return [(k["time"], k["value"]) for k in keys]

    # The idle muscle stays in the lowest band throughout; the soleus moves up through all of them,
    # one band shown at a time.
    assert shown("/drakecap/muscles/tibant_r/0/0") == [(0, True)]
    assert shown("/drakecap/muscles/tibant_r/0/3") == [(0, False)]
    # Keyed at most MUSCLE_KEYS_PER_S times a second (here every other frame) and at the end.
    step = int(np.ceil(30 / MUSCLE_KEYS_PER_S))
    keyed = [k for k in range(12) if k % step == 0 or k == 11]
    bands = {k: int(np.searchsorted(ACTIVATION_BANDS, activations[k, names.index("soleus_r")])) for k in keyed}
    assert sorted(set(bands.values())) == [0, 1, 2, 3]
    for band in range(4):
        first_shown = [t for t, v in shown(f"/drakecap/muscles/soleus_r/0/{band}") if v]
        assert first_shown == [min(k for k in keyed if bands[k] == band)]
