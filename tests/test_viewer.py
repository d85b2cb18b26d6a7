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
