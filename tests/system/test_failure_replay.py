"""A failure-injected replay of the wing, as people use it: the HTML file
opened offline in a real headless browser (Debian's chromium).

The controller is a continuous-time LQR gain (scipy Riccati) on actuators
1, 3, 4 of the 5-bar wing's linearization; actuator 3 fails at t = 1 s.
"""

import base64
import re
import shutil
import subprocess

import msgpack
import numpy as np
import pytest
import scipy.linalg
from conftest import GainDesign
from pydrake.geometry import StartMeshcat

from drake_sparse.systems.actuator_failures import FailureSchedule
from drake_sparse.systems.simulation import simulate
from drake_sparse.wing.closed_loop import build_wing_closed_loop
from drake_sparse.wing.lpv import wing_lpv_model

N, ACTIVE, FAILED, T_FAIL = 5, [1, 3, 4], 3, 1.0


def _design():
    model = wing_lpv_model()
    A0, Bs = model.A[0], model.Bu[0][:, ACTIVE]
    Q = np.diag([100.0] * N + [1.0] * N)
    P = scipy.linalg.solve_continuous_are(A0, Bs, Q, np.eye(len(ACTIVE)))
    K = np.zeros((1 + N, N, 2 * N))
    K[0][ACTIVE] = -Bs.T @ P
    return GainDesign(K, model, ACTIVE)


def _animation(html):
    for c in re.findall(
            r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", html):
        raw = base64.b64decode(c)
        if b"set_animation" in raw:
            return msgpack.unpackb(raw, raw=False, strict_map_key=False)
    raise AssertionError("no animation in the replay")


def _visible_keys(animation, suffix):
    for a in animation["animations"]:
        if a["path"].endswith(suffix):
            for track in a["clip"]["tracks"]:
                if track["name"] == ".visible":
                    return [(k["time"], k["value"]) for k in track["keys"]]
    raise AssertionError(f"no visibility track for {suffix}")


def _scale_keys(animation, suffix):
    for a in animation["animations"]:
        if a["path"].endswith(suffix):
            for track in a["clip"]["tracks"]:
                if track["name"] == ".scale":
                    return [(k["time"], k["value"]) for k in track["keys"]]
    raise AssertionError(f"no scale track for {suffix}")


def _colours(png):
    from PIL import Image

    a = np.asarray(Image.open(png).convert("RGB")).astype(int)
    r, g, b = a[..., 0], a[..., 1], a[..., 2]
    # The replay's colours (systems.replay, systems.actuator_failures):
    # active green (0.1, 0.75, 0.2), failed red (0.85, 0.1, 0.1).
    red = int(np.sum((r > 150) & (g < 70) & (b < 70)))
    green = int(np.sum((g > 120) & (r < 90) & (b < 110)))
    return red, green, len(np.unique(a.reshape(-1, 3), axis=0))


def test_a_failure_injected_replay_shows_the_failed_actuator_in_red(
        tmp_path):
    loop = build_wing_closed_loop(
        design=_design(), meshcat=StartMeshcat(),
        failures=FailureSchedule(events=[(T_FAIL, FAILED)]))
    path = tmp_path / "replay.html"
    tr = simulate(loop, duration=2.0, seed=0, record=True, html_path=path)
    assert np.all(tr.u[tr.t > T_FAIL, FAILED] == 0.0)
    assert np.max(np.abs(tr.u[tr.t < T_FAIL, FAILED])) > 0.1
    # In the recording (32 frames per second): the red sphere appears at
    # the failure's frame, the healthy marker and its rod vanish there.
    anim = _animation(path.read_text())
    frame = round(T_FAIL * 32)
    assert _visible_keys(anim, f"actuator_failed_{FAILED}") == [
        (0, False), (frame, True)]
    assert _visible_keys(anim, f"actuator_force_{FAILED}") == [
        (0, True), (frame, False)]
    # Each force arrow's length follows the applied force: its shaft's z
    # scale at frame f is u_j(f / 32) / F, F the 99th percentile of |u|,
    # clipped to +-1.5 (linear interpolation of the 0.02 s log;
    # systems.replay.animate_force_arrows), here checked against the
    # trajectory at the log times that are frames (every 0.5 s: 16
    # frames, 25 log periods).
    full = np.percentile(np.abs(tr.u[:, ACTIVE]), 99)
    for j in ACTIVE:
        keys = dict(_scale_keys(anim, f"actuator_force_{j}/shaft"))
        for f in range(0, round(T_FAIL * 32), 16):
            (k,) = np.flatnonzero(np.isclose(tr.t, f / 32))
            want = np.clip(tr.u[k, j] / full, -1.5, 1.5)
            want = want if abs(want) >= 1e-3 else 1e-3
            assert keys[f][2] == pytest.approx(want, abs=1e-9), (j, f)
    if shutil.which("chromium") is None:
        pytest.skip("chromium is not installed (apt-get install chromium)")
    png = tmp_path / "shot.png"
    # Virtual time: the page's clock runs 1.8 s, past the failure (1 s).
    subprocess.run(
        ["chromium", "--headless", "--no-sandbox", "--use-gl=swiftshader",
         "--enable-unsafe-swiftshader", "--window-size=800,600",
         "--virtual-time-budget=1800", f"--screenshot={png}",
         path.as_uri()],
        check=True, capture_output=True, timeout=120)
    red, green, n = _colours(png)
    # Drawn: hundreds of colours (the wing, its shading, the grid) and the
    # two healthy actuators' green markers; advanced: the red sphere is
    # hidden until the failure's frame, and it shows.
    assert n > 200 and green > 0 and red > 0
