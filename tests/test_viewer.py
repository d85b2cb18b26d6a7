"""MuJoCo's viewer runs the compiled closed loop (needs a display: run under Xvfb, as .ci/run
does; without one the test fails rather than skips, so a broken viewer cannot pass)."""

import os
import subprocess
import sys
import textwrap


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
    env = dict(os.environ)
    env.pop("MUJOCO_GL", None)  # the viewer needs a real (virtual) display, not EGL
    cmd = [sys.executable, "-c", script]
    if not env.get("DISPLAY"):
        cmd = ["xvfb-run", "-a", "-s", "-screen 0 1280x720x24"] + cmd
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and "ok" in out.stdout, out.stdout + out.stderr


def test_cli_viewer_opens_and_keeps_running():
    """``python -m ftf_mj.run manipulators --viewer`` opens the interactive viewer and keeps
    simulating until the window closes: alive after a few seconds, nothing on stderr."""
    import signal
    import time

    env = dict(os.environ)
    env.pop("MUJOCO_GL", None)
    cmd = [sys.executable, "-m", "ftf_mj.run", "manipulators", "--viewer"]
    if not env.get("DISPLAY"):
        cmd = ["xvfb-run", "-a", "-s", "-screen 0 1280x720x24"] + cmd
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)
    try:
        time.sleep(8.0)
        alive = proc.poll() is None
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        _, err = proc.communicate(timeout=30)
    assert alive, err
    assert "Traceback" not in err and "error" not in err.lower(), err
