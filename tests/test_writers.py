"""One writer for every output (``ftf_mj.outputs``): special files refused in one line, links
never followed, streams named on purpose written into, a run directory saved as one, a full
disk or ``ulimit -f`` one line naming the file and the errno with nothing half-written left,
append-only stores repaired, and a reader of stdout that goes away ending nothing.

Every case hashes what it did not name (a victim file, a FIFO and a device node made here,
the run directory) before and after. Full disks are small tmpfs mounts where this machine
allows one (root), file-size limits ``RLIMIT_FSIZE`` in a subprocess.
"""

from __future__ import annotations

import hashlib
import json
import os
import resource
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import pytest
from cli_checks import TINY, one_line  # tests/ is on the path (pytest)

from ftf_mj import outputs
from ftf_mj.errors import ConfigError
from ftf_mj.run import main
from ftf_mj.sim import io as run_io
from ftf_mj.viz import replay


def state(root: Path) -> dict[str, tuple]:
    """Every entry under ``root``: its kind and content hash (files), target (links), device
    number (nodes); FIFOs are never opened."""
    out = {}
    for path in sorted(root.rglob("*")):
        st = os.lstat(path)
        rel = path.relative_to(root).as_posix()
        if stat.S_ISLNK(st.st_mode):
            out[rel] = ("link", os.readlink(path))
        elif stat.S_ISREG(st.st_mode):
            out[rel] = ("file", hashlib.sha256(path.read_bytes()).hexdigest(), st.st_ino)
        elif stat.S_ISDIR(st.st_mode):
            out[rel] = ("dir",)
        else:
            out[rel] = ("node", stat.S_IFMT(st.st_mode), st.st_rdev)
    return out


def make_specials(d: Path, ext: str = ".xml") -> list[str]:
    """In ``d``: a victim file and the special targets that must never be replaced or written
    (a FIFO, a link to /proc/self/fd/1, a link to a directory, a directory and, as root, a
    character device like /dev/null); returns the targets' names."""
    d.mkdir(exist_ok=True)
    (d / "victim.txt").write_text("do not touch\n")
    os.mkfifo(d / f"fifo{ext}")
    (d / f"fd1{ext}").symlink_to("/proc/self/fd/1")
    (d / f"to_dir{ext}").symlink_to(d)
    (d / f"dir{ext}").mkdir()
    names = [f"fifo{ext}", f"fd1{ext}", f"to_dir{ext}", f"dir{ext}"]
    try:
        os.mknod(d / f"dev{ext}", 0o600 | stat.S_IFCHR, os.makedev(1, 3))
        names.append(f"dev{ext}")
    except OSError:
        pass  # not root: the FIFO stands for the special files
    return names


@pytest.fixture
def specials(tmp_path):
    d = tmp_path / "targets"
    return d, make_specials(d)


@pytest.fixture
def tmpfs(tmp_path):
    """A 96 KiB tmpfs (a disk that fills up), or skip where mounting is not allowed."""
    mnt = tmp_path / "small"
    mnt.mkdir()
    if os.geteuid() != 0 or not shutil.which("mount") or subprocess.run(
            ["mount", "-t", "tmpfs", "-o", "size=96k", "tmpfs", str(mnt)],
            capture_output=True, check=False).returncode:
        pytest.skip("cannot mount a small tmpfs here (needs root)")
    yield mnt
    subprocess.run(["umount", "-l", str(mnt)], check=False)


ROOT = Path(__file__).resolve().parents[1]


def child_env() -> dict:
    """The environment of a child ``python -m ftf_mj...`` run from another directory: this
    checkout first on the path (not whichever ftf_mj is installed)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [env.get("PYTHONPATH")])])
    return env


def _cli(*argv, **kwargs) -> subprocess.CompletedProcess:
    kwargs.setdefault("capture_output", True)
    kwargs.setdefault("env", child_env())
    return subprocess.run([sys.executable, "-m", "ftf_mj.run", *argv], text=True,
                          timeout=kwargs.pop("timeout", 180), check=False, **kwargs)


# -- special targets and links ------------------------------------------------------------------


@pytest.mark.parametrize("flag", ["--export-xml", "--rerun", "--video"])
def test_special_targets_are_refused_before_any_work(tmp_path, capsys, flag):
    d = tmp_path / "targets"
    names = make_specials(d, ".gif" if flag == "--video" else ".xml")
    before = state(d)
    for name in names:
        assert main(["agents", *TINY, "--out", str(tmp_path / "run"), flag, str(d / name)]) == 2
        line = one_line(capsys, flag)
        assert "refusing" in line or "directory" in line, line
        assert state(d) == before
    assert not (tmp_path / "run").exists()


def test_a_link_to_a_file_is_replaced_never_followed(specials, capsys):
    d, _ = specials
    (d / "v.xml").symlink_to(d / "victim.txt")
    os.link(d / "victim.txt", d / "hard.xml")
    for name in ("v.xml", "hard.xml"):
        assert main(["agents", "--export-xml", str(d / name)]) == 0
        assert (d / name).read_text().startswith("<mujoco")
        assert not (d / name).is_symlink()
    capsys.readouterr()
    assert (d / "victim.txt").read_text() == "do not touch\n"  # the other names keep it
    assert not [p for p in d.iterdir() if outputs.is_temporary(p)]


def test_a_video_never_writes_through_a_link(tmp_path, capsys):
    (tmp_path / "victim").write_text("keep")
    (tmp_path / "v.gif").symlink_to(tmp_path / "victim")
    assert main(["agents", "--video", str(tmp_path / "v.gif"), "--duration", "0.04"]) == 0
    capsys.readouterr()
    assert (tmp_path / "victim").read_text() == "keep"
    assert (tmp_path / "v.gif").read_bytes()[:3] == b"GIF"


def test_figures_never_write_through_a_hard_link(tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["agents", *TINY, "--out", str(run)]) == 0
    (run / "figures").mkdir()
    (tmp_path / "victim.png").write_bytes(b"keep")
    os.link(tmp_path / "victim.png", run / "figures" / "fig1_topology.png")
    assert replay.main([str(run), "--plots"]) == 0
    capsys.readouterr()
    assert (tmp_path / "victim.png").read_bytes() == b"keep"
    assert (run / "figures" / "fig1_topology.png").read_bytes()[:4] == b"\x89PNG"


def test_outputs_refuse_special_files_at_the_last_moment(tmp_path):
    target = tmp_path / "out.json"
    with pytest.raises(ConfigError, match="FIFO"), outputs.atomic_path(target) as tmp:
        tmp.write_text("{}")
        os.mkfifo(target)  # appeared while writing: still never replaced
    assert stat.S_ISFIFO(os.lstat(target).st_mode)
    assert [p.name for p in tmp_path.iterdir()] == ["out.json"]


# -- streams named on purpose; readers that go away -----------------------------------------------


#: A private /dev for a child run as root (a mount namespace): were a regression to rename
#: over /dev/stdout or /dev/null, it would replace this copy, not the machine's.
PRIVATE_DEV = ("mount -t tmpfs tmpfs /dev && ln -s /proc/self/fd/1 /dev/stdout && "
               "ln -s /proc/self/fd/2 /dev/stderr && mknod -m 666 /dev/null c 1 3 && "
               "mknod -m 666 /dev/urandom c 1 9 && exec \"$@\"")


def _system_stream_cli(*argv, cwd: Path) -> subprocess.CompletedProcess:
    """``_cli`` for outputs named /dev/...: as root, inside a private /dev (or skipped)."""
    if os.geteuid() != 0:
        return _cli(*argv, cwd=cwd)  # cannot replace anything in /dev
    if not shutil.which("unshare") or subprocess.run(
            ["unshare", "-m", "true"], capture_output=True, check=False).returncode:
        pytest.skip("as root, writing to /dev/... is tested in a private mount namespace")
    return subprocess.run(["unshare", "-m", "sh", "-c", PRIVATE_DEV, "sh", sys.executable,
                           "-m", "ftf_mj.run", *argv], cwd=cwd, env=child_env(), text=True,
                          capture_output=True, timeout=180, check=False)


def test_dash_and_dev_stdout_are_written_into(tmp_path):
    for name in ("-", "/dev/stdout", "/dev/stderr", "/dev/null", "/dev/fd/1"):
        assert outputs.is_stream(name), name
    assert not outputs.is_stream(tmp_path / "fd1") and not outputs.is_stream("./-")
    for name in ("-", "/dev/stdout"):
        proc = (_cli if name == "-" else _system_stream_cli)("agents", "--export-xml", name,
                                                             cwd=tmp_path)
        assert proc.returncode == 0, proc.stderr
        assert proc.stdout.startswith("<mujoco"), proc.stdout[:80]
    proc = _system_stream_cli("agents", "--export-xml", "/dev/null", cwd=tmp_path)
    assert proc.returncode == 0 and not proc.stdout.startswith("<mujoco"), proc.stderr
    assert list(tmp_path.iterdir()) == []  # no file named "-", nothing renamed over a stream


def test_a_stream_that_is_closed_is_one_line(tmp_path):
    proc = _cli("agents", "--export-xml", "-", cwd=tmp_path, stdout=None,
                capture_output=False, stderr=subprocess.PIPE, preexec_fn=lambda: os.close(1))
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
    assert "not open" in proc.stderr and list(tmp_path.iterdir()) == []


def test_a_reader_that_goes_away_ends_nothing(tmp_path):
    """``... | head``: the table loses its reader, the run is still written; an output sent
    to stdout itself ends quietly with 141."""
    for argv, code in ((["agents", *TINY, "--out", "run"], 0),
                       (["agents", "--export-xml", "-"], 141), (["--list"], 0)):
        proc = subprocess.Popen([sys.executable, "-m", "ftf_mj.run", *argv], cwd=tmp_path,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=child_env())
        proc.stdout.close()  # the reader is gone before the first line
        err = proc.stderr.read().decode()
        assert proc.wait(timeout=180) == code, err
        assert "Traceback" not in err and "Exception ignored" not in err, err
    assert (tmp_path / "run" / "manifest.json").is_file()


def test_a_closed_stdout_ends_nothing(tmp_path):
    proc = _cli("agents", *TINY, "--out", "run", cwd=tmp_path, stdout=None,
                capture_output=False, stderr=subprocess.PIPE, preexec_fn=lambda: os.close(1))
    assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stderr
    assert (tmp_path / "run" / "manifest.json").is_file()


# -- a run directory is saved as one ---------------------------------------------------------------


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    """The files of two different saves of the same run directory."""
    root = tmp_path_factory.mktemp("two")
    assert main(["agents", *TINY, "--out", str(root / "a")]) == 0
    assert main(["agents", "--duration", "0.04", "--quiet", "--out", str(root / "b")]) == 0
    return root / "a", root / "b"


@pytest.mark.parametrize("name", run_io.RUN_FILES)
def test_a_directory_mixing_two_saves_is_refused(two_runs, tmp_path, capsys, name):
    a, b = two_runs
    mixed = tmp_path / "mixed"
    shutil.copytree(b, mixed)
    shutil.copy(a / name, mixed / name)  # a save that stopped after renaming some files
    rrd = tmp_path / "r.rrd"
    assert replay.main([str(mixed), "--rerun", str(rrd)]) == 2
    one_line(capsys, "mixes files of two saves")
    assert not rrd.exists()
    shutil.copy(b / name, mixed / name)
    assert replay.main([str(mixed), "--rerun", str(rrd)]) == 0
    capsys.readouterr()


def test_a_run_saved_before_manifests_still_replays(two_runs, tmp_path, capsys):
    old = tmp_path / "old"
    shutil.copytree(two_runs[0], old)
    (old / run_io.MANIFEST).unlink()
    assert replay.main([str(old), "--rerun", str(tmp_path / "r.rrd")]) == 0
    capsys.readouterr()


def test_a_full_disk_keeps_the_previous_run(tmpfs, tmp_path, capsys):
    run = tmpfs / "run"
    assert main(["agents", *TINY, "--out", str(run)]) == 0
    capsys.readouterr()
    before = state(tmpfs)
    assert main(["agents", "--duration", "2", "--quiet", "--out", str(run), "--set",
                 "sim.record_every=1"]) == 2
    line = one_line(capsys, "No space left on device (ENOSPC)")
    assert "trajectory.npz" in line
    assert state(tmpfs) == before  # the old run, whole; no temporary left
    assert replay.main([str(run), "--rerun", str(tmp_path / "r.rrd")]) == 0
    capsys.readouterr()


def test_a_recording_onto_a_full_disk_is_one_line_not_a_hang(tmpfs, tmp_path):
    proc = _cli("agents", "--duration", "2", "--quiet", "--out", str(tmp_path / "run"),
                "--rerun", str(tmpfs / "run.rrd"), timeout=120)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
    assert "run.rrd" in proc.stderr and "ENOSPC" in proc.stderr
    assert list(tmpfs.iterdir()) == []  # neither a truncated recording nor its temporary
    assert (tmp_path / "run" / "manifest.json").is_file()  # the run itself was saved


def _limited(kib: int):
    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (kib * 1024, resource.RLIM_INFINITY))
    return limit


def test_a_file_size_limit_is_one_line_naming_the_file(tmp_path):
    """``ulimit -f``: SIGXFSZ is ignored, the write fails with EFBIG, nothing is left."""
    proc = _cli("agents", "--duration", "2", "--quiet", "--out", str(tmp_path / "run"),
                "--set", "sim.record_every=1", preexec_fn=_limited(20))
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
    assert "trajectory.npz" in proc.stderr and "EFBIG" in proc.stderr
    assert not (tmp_path / "run").exists() or not list((tmp_path / "run").iterdir())


# -- append-only stores ---------------------------------------------------------------------------


def test_an_append_that_fails_is_cut_back(tmpfs):
    store = tmpfs / "rows.csv"
    store.write_bytes(b"a,b\r\n1,2\r\n")
    before = store.read_bytes()
    with pytest.raises(ConfigError, match=r"rows.csv: No space left on device \(ENOSPC\)"):
        outputs.append_bytes(store, b"3,4\r\n" * 40_000)
    assert store.read_bytes() == before


def test_a_store_with_a_second_name_is_copied_before_appending(tmp_path):
    store, other = tmp_path / "rows.csv", tmp_path / "snapshot.csv"
    store.write_bytes(b"a\n1\n")
    os.link(store, other)
    outputs.append_bytes(store, b"2\n")
    assert store.read_bytes() == b"a\n1\n2\n" and other.read_bytes() == b"a\n1\n"


@pytest.mark.parametrize("content, kept, dropped", [
    (b"a,b\n1,2\n3,", b"a,b\n1,2\n", b"3,"), (b"a,b\n1,2", b"a,b\n", b"1,2"),
    (b"a,b\n1,2\n", b"a,b\n1,2\n", b""), (b"", b"", b"")])
def test_an_incomplete_last_line_is_dropped(tmp_path, content, kept, dropped):
    store = tmp_path / "rows.csv"
    store.write_bytes(content)
    assert outputs.repair_tail(store) == dropped and store.read_bytes() == kept


def test_a_store_that_is_a_link_is_refused(tmp_path):
    (tmp_path / "victim").write_bytes(b"a\n")
    (tmp_path / "rows.csv").symlink_to(tmp_path / "victim")
    with pytest.raises(ConfigError, match="symbolic link; refusing to append"):
        outputs.append_bytes(tmp_path / "rows.csv", b"b\n")
    assert (tmp_path / "victim").read_bytes() == b"a\n"


# -- the suite's CSV and report, the leaderboard's outputs ----------------------------------------

SUITE = ["nominal", "--domain", "agents", "--runs", "3", "--threads", "1", "--chunk", "1",
         "--set", "sim.duration=0.05", "--set", "sim.dt=5e-4"]


def _suite(*argv) -> int:
    from ftf_mj import suite

    return suite.main([*SUITE, *argv])


def _keys(path: Path) -> list[str]:
    import csv

    with open(path, newline="") as fh:
        return [row["key"] for row in csv.DictReader(fh)]


@pytest.mark.parametrize("cut", [2, 25])  # the final \r\n; part of the last row
def test_a_suite_csv_cut_short_is_repaired_and_its_run_redone(tmp_path, capsys, cut):
    assert _suite("--out", str(tmp_path)) == 0
    (path,) = tmp_path.glob("suite_*.csv")
    full = path.read_bytes()
    path.write_bytes(full[:-cut])
    assert _suite("--out", str(tmp_path), "--runs", "4") == 0  # a row appended after the cut
    assert "dropped an incomplete last row" in capsys.readouterr().err
    keys = _keys(path)
    assert len(keys) == len(set(keys)) == 4
    assert path.read_bytes().count(b"\n") == full.count(b"\n") + 1
    from ftf_mj.suite import report

    (line,) = [x for x in report(tmp_path).splitlines() if x.startswith("| nominal")]
    assert line.split("|")[4].strip() == "4", line  # every run counted once


def test_suite_outputs_never_follow_links(tmp_path, capsys):
    assert _suite("--out", str(tmp_path / "out")) == 0
    capsys.readouterr()
    (path,) = (tmp_path / "out").glob("suite_*.csv")
    (tmp_path / "victim").write_text("keep")
    path.unlink()
    path.symlink_to(tmp_path / "victim")
    assert _suite("--out", str(tmp_path / "out")) == 2
    one_line(capsys, "symbolic link; refusing to append")
    path.unlink()
    from ftf_mj import suite

    assert _suite("--out", str(tmp_path / "out")) == 0
    (tmp_path / "atlas.json").symlink_to(tmp_path / "victim")
    assert suite.main(["report", str(tmp_path / "out"), "--json",
                       str(tmp_path / "atlas.json")]) == 0
    capsys.readouterr()
    assert (tmp_path / "victim").read_text() == "keep"
    assert json.loads((tmp_path / "atlas.json").read_text())


ROWS = [{"task": "ftf_mj/Formation-L0-v2", "policy": p, "seed": s, "return": r,
         "success": False, "diverged": False, "rms_tracking_error": 0.3,
         "settling_time": None, "effort": 0.1, "env_steps_per_s": 1000.0}
        for p, r in (("zero", 30.0), ("oracle", 800.0), ("pd", 400.0)) for s in (0, 1)]


def _store(path):
    path.write_text("".join(json.dumps(r) + "\n" for r in ROWS))
    return path


def test_leaderboard_outputs_never_follow_links(tmp_path, capsys):
    from ftf_mj.leaderboard.cli import main as leaderboard_main

    rows = _store(tmp_path / "rows.jsonl")
    (tmp_path / "victim").write_text("keep")
    names = {"--out": "page.md", "--json": "records.json", "--figure": "fig.png",
             "--calibration": "cal.md"}
    for name in names.values():
        (tmp_path / name).symlink_to(tmp_path / "victim")
    argv = ["--from-store", str(rows)]
    for flag, name in names.items():
        argv += [flag, str(tmp_path / name)]
    assert leaderboard_main(argv) == 0
    capsys.readouterr()
    assert (tmp_path / "victim").read_text() == "keep"
    assert (tmp_path / "page.md").read_text().startswith("# Leaderboard")
    assert (tmp_path / "fig.png").read_bytes()[:4] == b"\x89PNG"
    assert {r["policy"] for r in json.loads((tmp_path / "records.json").read_text())} == {
        "zero", "oracle", "pd"}


def test_the_leaderboard_writes_into_the_working_directory(tmp_path, monkeypatch, capsys):
    from ftf_mj import leaderboard
    from ftf_mj.leaderboard.cli import main as leaderboard_main

    package = Path(leaderboard.__file__).parents[1]
    page = package.parent / "docs" / "leaderboard.md"
    before = page.read_bytes() if page.exists() else None
    _store(tmp_path / "rows.jsonl")
    monkeypatch.chdir(tmp_path)
    assert leaderboard_main(["--from-store", "rows.jsonl", "--out", "docs/leaderboard.md",
                             "--figure", "docs/figures/leaderboard.png"]) == 0
    capsys.readouterr()
    assert (tmp_path / "docs" / "leaderboard.md").is_file()
    assert (tmp_path / "docs" / "figures" / "leaderboard.png").is_file()
    assert not (package / "docs").exists()
    assert (page.read_bytes() if page.exists() else None) == before
    assert leaderboard_main(["--from-store", "rows.jsonl"]) == 0  # no --out: no page at all
    assert sorted(p.name for p in tmp_path.iterdir()) == ["docs", "rows.jsonl"]
