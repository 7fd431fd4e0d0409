"""The Meshcat replay of a processed folder."""

import base64
import re

import numpy as np
import pytest

from drakecap.app.cli import main
from drakecap.io.opensim_files import R_GW, MarkerData, read_trc, write_trc
from drakecap.kinematics import write_kinematics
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


def _screenshot(chromium, page, png, timeout_s, attempts=2):
    """Chromium's headless screenshot of `page`; returns the tail of what Chromium printed.
    Seen here: a Chromium that now and then exits without writing one, so it has a second go."""
    import subprocess

    # The probe's flags: on this closed network Chromium's background connections are refused
    # or hang, and a shared profile or /dev/shm left by another Chromium can block a new one.
    printed = ""
    for attempt in range(attempts):
        command = [chromium, "--headless=new", "--no-sandbox", "--disable-gpu", "--use-gl=swiftshader",
                   "--enable-unsafe-swiftshader", "--disable-dev-shm-usage", "--disable-quic", "--no-first-run",
                   "--disable-background-networking", "--disable-component-update", "--disable-sync",
                   "--window-size=900,700", "--virtual-time-budget=8000",
                   f"--user-data-dir={png.parent / f'profile{attempt}'}", f"--screenshot={png}", page.as_uri()]
        try:
            done = subprocess.run(command, capture_output=True, text=True, timeout=timeout_s,
                                  start_new_session=True, cwd=png.parent)
            printed = done.stderr[-2000:]
        except subprocess.TimeoutExpired as stuck:
            # Seen in full runs on 2 cores: Chromium writes the screenshot, then does not exit.
            printed = (stuck.stderr or b"")[-2000:].decode(errors="replace")
        if png.is_file():
            break
    return printed


def test_the_skeleton_is_drawn_in_a_real_browser(processed, tmp_path):
    """Headless Chromium loads the exported page; the screenshot shows the skeleton's bone
    colour (warm beige, where floor and sky are grey) and the green contact spheres."""
    import shutil

    import cv2

    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        pytest.skip("Chromium not installed (Debian package chromium; .ci/run installs it)")
    plain, plain_png = tmp_path / "plain.html", tmp_path / "plain.png"
    plain.write_text("<html><body style='background:#f00'>drakecap</body></html>")
    printed = _screenshot(chromium, plain, plain_png, timeout_s=30)
    if not plain_png.is_file():
        pytest.skip(f"this Chromium cannot screenshot even a plain page: {printed[-500:]}")
    html, png = tmp_path / "viz.html", tmp_path / "viz.png"
    assert main(["export-html", str(processed), str(html)]) == 0
    printed = _screenshot(chromium, html, png, timeout_s=60)
    assert png.is_file(), f"Chromium wrote no screenshot of the replay; it printed: {printed}"
    image = cv2.imread(str(png))[:, :, ::-1].astype(int)
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    bone = (r > b + 12) & (r > 120)
    spheres = (g > r + 30) & (g > b + 20)
    assert bone.sum() > 100 and spheres.sum() > 10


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
