"""MuJoCo's viewer runs the compiled closed loop (needs a display: run under Xvfb, as .ci/run
does). Without a display and without ``xvfb-run`` the tests skip and say why; with
``FTF_MJ_REQUIRE_VIEWER=1`` (set by ``.ci/run``, which installs Xvfb) that skip is a failure,
so CI always proves the viewer."""

import os
import shutil
import subprocess
import sys
import textwrap

import pytest

#: Set to 1 where the viewer must be tested (CI): no display is then a failure, not a skip.
REQUIRE = "FTF_MJ_REQUIRE_VIEWER"


def _display_command(cmd: list[str]) -> list[str]:
    """``cmd`` under a display: the one there is, else a virtual one (``xvfb-run``); skips
    (or fails, with ``FTF_MJ_REQUIRE_VIEWER=1``) where there is neither."""
    if os.environ.get("DISPLAY"):
        return cmd
    if shutil.which("xvfb-run"):
        return ["xvfb-run", "-a", "-s", "-screen 0 1280x720x24"] + cmd
    reason = ("no display (DISPLAY is unset) and no xvfb-run to make one: install Xvfb "
              "(Debian: apt-get install xvfb xauth) to test MuJoCo's viewer")
    if os.environ.get(REQUIRE) == "1":
        pytest.fail(f"{REQUIRE}=1 but {reason}")
    pytest.skip(reason)


def _viewer_env() -> dict:
    env = dict(os.environ)
    env.pop("MUJOCO_GL", None)  # the viewer needs a real (virtual) display, not EGL
    return env


def test_viewer_runs_the_law_inside_the_physics():
    script = textwrap.dedent("""
        import numpy as np
        from ftf_mj.scenarios import get_scenario
        from ftf_mj.viz.viewer import run_passive
        model, data = run_passive(get_scenario("manipulators"), 2.0)
        assert data.time > 0.2, data.time
        assert np.all(np.isfinite(data.qpos)) and np.abs(data.ctrl[:12]).max() > 0
        print("ok", data.time, flush=True)
        import os
        os._exit(0)  # the viewer's GL thread can crash or hang at interpreter teardown
    """)
    cmd = _display_command([sys.executable, "-c", script])
    out = subprocess.run(cmd, env=_viewer_env(), capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and "ok" in out.stdout, out.stdout + out.stderr


def test_cli_viewer_opens_and_keeps_running():
    """``python -m ftf_mj.run manipulators --viewer`` opens the interactive viewer and keeps
    simulating until the window closes: alive after a few seconds, nothing on stderr."""
    import signal
    import time

    cmd = _display_command([sys.executable, "-m", "ftf_mj.run", "manipulators", "--viewer"])
    proc = subprocess.Popen(cmd, env=_viewer_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        time.sleep(8.0)
        alive = proc.poll() is None
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        _, err = proc.communicate(timeout=30)
    assert alive, err
    assert "Traceback" not in err and "error" not in err.lower(), err
