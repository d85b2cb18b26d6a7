"""The closed loop as a MuJoCo engine plugin: per model and per data, nothing process-global.

A user's own ``mjcb_control`` (set before or after ``make_model``), ``mj_resetData``, a new
``MjData(model)``, a copy, a second model stepped alongside, another plugin instance in the
same model and an exported MJCF loaded in a fresh process all give the CLI's trajectory bit
for bit (``==``); a plain MuJoCo model (Gymnasium's Reacher-v5) steps bit-identically with
ftf_mj models alive in the process.
"""

import json
import subprocess
import sys
import textwrap

import mujoco
import numpy as np
import pytest
from conftest import short

import ftf_mj
from ftf_mj.controllers import make_controller
from ftf_mj.native import layout as L
from ftf_mj.native.mjstruct import PROBE_PLUGIN, register_probe_plugin
from ftf_mj.native.scene import TEAM, compile_scene
from ftf_mj.run import main
from ftf_mj.sim.loop import Simulation, build_spec

CALLBACKS = ("control", "passive", "act_gain", "act_bias", "act_dyn")


@pytest.fixture
def clean_callbacks():
    """No mjcb_* set before the test, none left after it."""
    for name in CALLBACKS:
        getattr(mujoco, f"set_mjcb_{name}")(None)
    yield
    for name in CALLBACKS:
        getattr(mujoco, f"set_mjcb_{name}")(None)


def cli_trajectory(name: str, tmp_path, duration: float) -> dict:
    """The CLI's recorded trajectory (``python -m ftf_mj.run NAME``, shortened)."""
    out = tmp_path / f"cli_{name}"
    assert main([name, "--duration", str(duration), "--quiet", "--out", str(out)]) == 0
    with np.load(out / "trajectory.npz") as npz:
        return {k: npz[k] for k in npz.files}


def joint_path(model, data, sc, qpos_adr) -> np.ndarray:
    """qpos of the followers' joints at every recorded frame, stepping ``data`` with plain
    ``mj_step`` (what the CLI records at frame k is the state after k * record_every steps)."""
    every = sc.sim.record_every
    out = []
    for _ in range(sc.sim.n_steps // every):
        out.append(data.qpos[qpos_adr].copy())
        mujoco.mj_step(model, data, nstep=every)
    return np.array(out)


def recorded_q(traj: dict) -> np.ndarray:
    return traj["q"] if "q" in traj else traj["position"]


CASES = [("agents", 0.4), ("manipulators", 0.2)]


@pytest.mark.parametrize("name, duration", CASES)
def test_a_user_control_callback_before_and_after_make_model(name, duration, tmp_path,
                                                             clean_callbacks):
    """The law is not a callback: the user's own mjcb_control runs too, and changes nothing."""
    want = recorded_q(cli_trajectory(name, tmp_path, duration))
    sc = short(name, duration)
    qpos_adr = Simulation(sc).index.qpos_adr
    calls = []
    mujoco.set_mjcb_control(lambda m, d: calls.append(d.time))  # before make_model
    model, data = ftf_mj.make_model(sc)
    np.testing.assert_array_equal(joint_path(model, data, sc, qpos_adr), want)
    assert calls, "the user's callback was not called"
    mujoco.set_mjcb_control(None)
    model, data = ftf_mj.make_model(sc)
    calls.clear()
    mujoco.set_mjcb_control(lambda m, d: calls.append(d.time))  # after make_model
    np.testing.assert_array_equal(joint_path(model, data, sc, qpos_adr), want)
    assert calls
    assert mujoco.get_mjcb_passive() is None and mujoco.get_mjcb_act_gain() is None


@pytest.mark.parametrize("name, duration", CASES + [("mixed", 0.2)])
def test_reset_and_a_new_mjdata_restart_the_closed_loop(name, duration, tmp_path):
    """mj_resetData (the plugin's reset) and MjData(model) (init, then reset) start at the
    keyframe ``initial``: the closed loop at t = 0, controller states included."""
    want = recorded_q(cli_trajectory(name, tmp_path, duration))
    sc = short(name, duration)
    qpos_adr = Simulation(sc).index.qpos_adr
    model, data = ftf_mj.make_model(sc)
    mujoco.mj_step(model, data, nstep=137)  # somewhere else entirely
    data.userdata[:] = 3.0
    mujoco.mj_resetData(model, data)
    assert data.time == 0.0 and np.array_equal(data.act, model.key_act[0])
    np.testing.assert_array_equal(joint_path(model, data, sc, qpos_adr), want)
    fresh = mujoco.MjData(model)
    np.testing.assert_array_equal(joint_path(model, fresh, sc, qpos_adr), want)


def test_a_copied_data_and_a_second_model_step_alongside():
    """Per data and per model: a copy mid-run continues exactly as the original; an agents
    model and an arms model stepped in turn each equal their solo runs."""
    sa, sm = short("agents", 0.3), short("manipulators", 0.1)
    ma, da = ftf_mj.make_model(sa)
    mm, dm = ftf_mj.make_model(sm)
    solo_a, solo_m = mujoco.MjData(ma), mujoco.MjData(mm)
    mujoco.mj_step(ma, solo_a, nstep=300)
    mujoco.mj_step(mm, solo_m, nstep=500)
    for _ in range(100):
        mujoco.mj_step(ma, da, nstep=3)
        mujoco.mj_step(mm, dm, nstep=5)
    np.testing.assert_array_equal(da.qpos, solo_a.qpos)
    np.testing.assert_array_equal(dm.qpos, solo_m.qpos)
    np.testing.assert_array_equal(dm.act, solo_m.act)
    copy = mujoco.MjData(ma)
    mujoco.mj_copyData(copy, ma, da)
    mujoco.mj_step(ma, da, nstep=50)
    mujoco.mj_step(ma, copy, nstep=50)
    np.testing.assert_array_equal(copy.qpos, da.qpos)
    np.testing.assert_array_equal(copy.act, da.act)


def test_the_scene_instantiates_its_plugin_and_no_global_hook():
    sc = short("agents", 0.1)
    model, data = ftf_mj.make_model(sc)
    assert model.nplugin == 1 and model.npluginstate == 0  # the state is act, the scratch userdata
    team = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_PLUGIN, TEAM)
    assert model.numeric_data[model.numeric_adr[0] + L.H_INSTANCE] == team
    n_inputs = 2 * sc.n_followers
    assert np.all(model.actuator_plugin[:n_inputs] == team)  # inputs ...
    assert np.all(model.actuator_plugin == team)  # ... controller states and the leader
    for name in CALLBACKS:
        assert getattr(mujoco, f"get_mjcb_{name}")() is None


def test_another_plugin_instance_in_the_same_model():
    """The block names its instance: with an unrelated instance declared first (ours is then
    instance 1), the closed loop is the same, bit for bit."""
    sc = short("agents", 0.2)
    reference = Simulation(sc, law=make_controller(sc, Simulation(sc).graph))
    spec = build_spec(sc)
    register_probe_plugin()  # a do-nothing plugin type (the struct offsets use it)
    spec.activate_plugin(PROBE_PLUGIN)
    spec.add_plugin(name="other", plugin_name=PROBE_PLUGIN, active=True)
    model, _, _ = compile_scene(sc, reference.graph, spec, "continuous", reference.law)
    assert model.nplugin == 2
    assert model.numeric_data[model.numeric_adr[0] + L.H_INSTANCE] == 1
    model.key_qpos[0], model.key_qvel[0] = reference.model.key_qpos[0], reference.model.key_qvel[0]
    model.key_act[0] = reference.model.key_act[0]
    model.numeric_data[model.numeric_adr[0] + L.H_RESET_KEY] = 0
    data = mujoco.MjData(model)
    ref = mujoco.MjData(reference.model)
    mujoco.mj_step(model, data, nstep=200)
    mujoco.mj_step(reference.model, ref, nstep=200)
    np.testing.assert_array_equal(data.qpos, ref.qpos)
    np.testing.assert_array_equal(data.act, ref.act)


def test_mujoco_rollout_and_batch_run_the_plugin():
    """mujoco.rollout in threads (tests/test_native.py checks the trajectory) and
    mujoco.batch.Batch run it; every member equals a plain mj_step loop."""
    batch = pytest.importorskip("mujoco.batch")
    model, data = ftf_mj.make_model(short("manipulators", 0.1))
    ref = mujoco.MjData(model)
    mujoco.mj_step(model, ref, nstep=100)
    bt = batch.Batch(model, nsim=3, nthread=2)
    for _ in range(100):
        bt.step()
    qpos = bt.bind("qpos")
    for k in range(3):
        np.testing.assert_array_equal(qpos[k], ref.qpos)


_FRESH = textwrap.dedent("""
    import json, sys
    import mujoco, numpy as np
    import ftf_mj
    model, data = ftf_mj.load_model(sys.argv[1])
    mujoco.mj_step(model, data, nstep=int(sys.argv[2]))
    print(json.dumps(data.qpos.tolist()))
""")


def test_the_exported_mjcf_runs_in_a_fresh_process(tmp_path):
    """``--export-xml`` declares the plugin; ``ftf_mj.load_model`` registers it in a new
    process and the file compiles to the same closed loop (17 significant digits)."""
    path = tmp_path / "agents.xml"
    assert main(["agents", "--export-xml", str(path)]) == 0
    proc = subprocess.run([sys.executable, "-c", _FRESH, str(path), "250"], capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    model, data = ftf_mj.make_model("agents")
    mujoco.mj_step(model, data, nstep=250)
    np.testing.assert_array_equal(np.array(json.loads(proc.stdout.splitlines()[-1])), data.qpos)


_REACHER = textwrap.dedent("""
    import json, sys
    import gymnasium as gym, numpy as np
    def episode(between=None):
        env = gym.make("Reacher-v5")
        obs, _ = env.reset(seed=3)
        out, rng = [obs.tolist()], np.random.default_rng(0)
        for _ in range(200):
            out.append(env.step(rng.uniform(-1, 1, 2))[0].tolist())
            if between is not None:
                between()
        env.close()
        return out
""")


def test_a_plain_mujoco_model_is_untouched():
    """Gymnasium's Reacher-v5: a process that never imported ftf_mj, and this one with two
    ftf_mj models alive and stepping between Reacher's steps, give the same episode (==)."""
    pytest.importorskip("gymnasium.envs.mujoco.reacher_v5")
    proc = subprocess.run([sys.executable, "-c", _REACHER + "print(json.dumps(episode()))"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    without = np.array(json.loads(proc.stdout.splitlines()[-1]))
    namespace: dict = {}
    exec(_REACHER, namespace)  # noqa: S102
    ma, da = ftf_mj.make_model(short("agents", 0.1))
    mm, dm = ftf_mj.make_model(short("manipulators", 0.1))

    def step_ours():
        mujoco.mj_step(ma, da, nstep=2)
        mujoco.mj_step(mm, dm, nstep=2)

    with_ours = np.array(namespace["episode"](step_ours))
    np.testing.assert_array_equal(with_ours, without)
    assert np.all(np.isfinite(da.qpos)) and da.ctrl.any() and dm.ctrl.any()
