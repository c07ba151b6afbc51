"""The fault matrix: hostile but realistic inputs and settings, each one line on stderr with
the promised exit code, no traceback, every output that exists readable, no temporary file
left behind. (Analytic plant, short runs: small and fast.)"""

import json
import subprocess
import sys
import zipfile

import numpy as np
import pytest


def vsvision(*args, cwd=None, timeout=120):
    return subprocess.run([sys.executable, "-m", "vsvision", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=timeout)


def one_line(r) -> str:
    err = r.stderr.strip().splitlines()
    assert "Traceback" not in r.stderr, r.stderr
    assert len(err) == 1, r.stderr
    return err[0]


def no_tmp(folder):
    left = [p for p in folder.rglob("*") if p.name.endswith(".tmp")]
    assert not left, left


@pytest.fixture
def inputs(tmp_path):
    import cv2

    from vsvision.resources import resource

    fs = sorted(resource("data", "sample").glob("f*_even.png"))[:4]
    good = np.stack([cv2.imread(str(f), cv2.IMREAD_UNCHANGED) for f in fs])
    np.save(tmp_path / "good.npy", good)
    (tmp_path / "zero.npy").write_bytes(b"")
    (tmp_path / "corrupt.npz").write_bytes(b"PK\x03\x04 not a zip")
    np.savez_compressed(tmp_path / "zeros.npz", frames=np.zeros((50, 1024, 1024), np.uint8))
    import io

    from numpy.lib import format as npformat

    head = io.BytesIO()
    npformat.write_array_header_1_0(head, {"descr": "|u1", "fortran_order": False,
                                           "shape": (10, 10 ** 7, 10 ** 8)})
    with zipfile.ZipFile(tmp_path / "declared.npz", "w") as z:
        z.writestr("frames.npy", npformat.magic(1, 0) + head.getvalue()[8:])
    return tmp_path


@pytest.mark.parametrize("case, args, message", [
    ("zero-byte npy after a good one", ["good.npy", "zero.npy"], "zero.npy"),
    ("corrupt npz", ["corrupt.npz"], "not a readable .npz"),
    ("npz declaring 1e15 pixels", ["declared.npz"], "more than the 67108864"),
])
def test_bad_stacks_are_one_line_and_keep_the_earlier_frames(inputs, case, args, message):
    out = inputs / "x.csv"
    r = vsvision("extract", *[str(inputs / a) for a in args], "--out", str(out))
    assert r.returncode == 2 and message in one_line(r), case
    rows = out.read_text().splitlines()
    assert rows[0].startswith("frame,field,t_s")
    if case.startswith("zero-byte"):
        assert len(rows) > 1                      # the good file's frames were written
    no_tmp(inputs)


def test_a_small_npz_of_zeros_is_read_frame_by_frame(inputs):
    """50 MB of zeros in a ~50 kB archive: read one frame at a time (not the whole member);
    another camera's size: unlabelled blobs (none here), said in one line."""
    r = vsvision("extract", str(inputs / "zeros.npz"), "--out", str(inputs / "z.csv"))
    assert r.returncode == 0 and "1024x1024 images match neither" in one_line(r)
    assert (inputs / "z.csv").read_text().count("\n") == 1


def test_a_huge_png_header_and_a_fifo_are_refused(tmp_path):
    import os
    import struct
    import zlib

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + \
            struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", 60000, 60000, 8, 0,
                                                             0, 0, 0)) + chunk(b"IEND", b"")
    (tmp_path / "big.png").write_bytes(png)
    r = vsvision("extract", str(tmp_path / "big.png"), "--out", str(tmp_path / "x.csv"))
    assert r.returncode == 2 and "60000x60000" in one_line(r)
    os.mkfifo(tmp_path / "pipe.npy")
    r = vsvision("extract", str(tmp_path / "pipe.npy"), "--out", str(tmp_path / "y.csv"),
                 timeout=60)
    assert r.returncode == 2 and "not a regular file" in one_line(r)


@pytest.mark.parametrize("out, message", [
    ("good.npy", "is one of the inputs"), ("", "empty path"), (".", "is a folder"),
    ("/dev/null", "not a regular file"), ("good.npy/x.csv", "is a file, not a folder"),
])
def test_extract_refuses_bad_output_paths(inputs, out, message):
    before = (inputs / "good.npy").read_bytes()
    target = out if out in ("", "/dev/null") else str(inputs / out)
    r = vsvision("extract", str(inputs / "good.npy"), "--out", target, cwd=inputs)
    assert r.returncode == 2 and message in one_line(r)
    assert (inputs / "good.npy").read_bytes() == before          # the input is intact


@pytest.mark.parametrize("out, message", [("", "empty path"), ("f/run", "is a file")])
def test_run_refuses_bad_output_folders(tmp_path, out, message):
    (tmp_path / "f").write_text("a file")
    r = vsvision("run", "helix", "--renderer", "analytic", "--out",
                 out and str(tmp_path / out), cwd=tmp_path)
    assert r.returncode == 2 and message in one_line(r)


@pytest.mark.parametrize("args, code, message", [
    (["--fault", "dropout=1.0"], 3, "safe stop"),
    (["--fault", "spurious=20"], 0, None),
    (["--fault", "noise_burst=[0.0,10.0,1e6]"], 3, "safe stop"),
    (["--set", "start.distance_m=5.0"], 3, "safe stop"),
    (["--set", "timing.field=odd", "--set", "timing.field_offset_s=1.0"], 2,
     "field_offset_s"),
    (["--set", "timing.duration_s=40"], 2, "from the cube"),
    (["--set", "motion={type='constant', screw=[0, 0, 0.2, 0, 0, 0]}"], 2, "from the cube"),
    (["--set", "timing.latency_s=0.3"], 3, "diverged"),
    (["--seed", "-1"], 2, "seed"),
])
def test_valid_looking_settings_end_as_promised(tmp_path, args, code, message):
    out = tmp_path / "r"
    r = vsvision("run", "helix", "--renderer", "analytic", "--out", str(out), "-q", *args)
    assert r.returncode == code, r.stderr
    if message is None:
        assert r.stderr == ""
    else:
        assert message in one_line(r)
    if out.exists() and code != 2:
        json.loads((out / "metrics.json").read_text())            # every output readable
        with np.load(out / "log.npz") as z:
            assert "T" in z.files
        no_tmp(out)


@pytest.mark.parametrize("args, message", [
    (["bench", "--repeat", "0"], "--repeat"),
    (["score", "a.csv", "b.csv", "--match-px", "nan"], "--match-px"),
    (["score", "a.csv", "b.csv", "--match-px", "-1"], "--match-px"),
    (["render", "helix", "--out", "x", "--frames", "0"], "--frames"),
])
def test_bad_arguments_are_one_line(tmp_path, args, message):
    r = vsvision(*args, cwd=tmp_path)
    assert r.returncode == 2 and message in one_line(r)


def test_a_camera_file_with_an_absurd_focal_length(tmp_path):
    (tmp_path / "cam.toml").write_text("fx = 1e300\nfy = 330.0\nu0 = 256.0\nv0 = 128.0\n"
                                       "width = 512\nheight = 256\n")
    r = vsvision("extract", "--camera", str(tmp_path / "cam.toml"), "--out",
                 str(tmp_path / "x.csv"))
    assert r.returncode == 2 and "'fx'" in one_line(r)


def test_bad_urdf_files(tmp_path):
    (tmp_path / "bad.urdf").write_text("not xml")
    bomb = ('<?xml version="1.0"?>\n<!DOCTYPE b [<!ENTITY a "aaaaaaaaaa">'
            + "".join(f'<!ENTITY a{i + 1} "{("&a;" if i == 0 else f"&a{i};") * 10}">'
                      for i in range(8)) + ']>\n<robot name="&a8;"></robot>\n')
    (tmp_path / "bomb.urdf").write_text(bomb)
    for name in ("bad.urdf", "bomb.urdf"):
        r = vsvision("run", "helix", "--renderer", "analytic", "--out", str(tmp_path / name[:3]),
                     "--set", f"robot.urdf={tmp_path / name}", timeout=60)
        assert r.returncode == 2 and "URDF" in one_line(r)


# ---- interrupts: made deterministic by the loop's test hook (the signal sent at step k);
# every subprocess has a timeout, the watchdog that fails a test that would hang

def _hooked(signal_name: str, step: int) -> dict:
    import os

    return {**os.environ, "VSVISION_TEST_SIGNAL": signal_name,
            "VSVISION_TEST_SIGNAL_AT_STEP": str(step)}


@pytest.mark.parametrize("renderer", ["analytic", "pybullet"])
@pytest.mark.parametrize("sig, code", [("INT", 130), ("TERM", 143)])
def test_an_interrupted_run_writes_everything_it_did(tmp_path, renderer, sig, code):
    out = tmp_path / "r"
    r = subprocess.run([sys.executable, "-m", "vsvision", "run", "helix", "--renderer",
                        renderer, "--out", str(out)], capture_output=True, text=True,
                       env=_hooked(sig, 40), timeout=120)
    assert r.returncode == code and "Traceback" not in r.stderr, r.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["status"] == "interrupted" and m["steps"] == 40
    assert (out / "report.md").exists() and (out / "velocities.png").exists()
    no_tmp(out)


def test_an_interrupted_study_stops_and_resumes_the_interrupted_run(tmp_path):
    """Ctrl-C inside a run of a serial study: the study stops (130), the run is no row, and a
    resume runs it."""
    out = tmp_path / "s"
    args = [sys.executable, "-m", "vsvision", "study", "calibration", "--quick",
            "--workers", "1", "--out", str(out)]
    r = subprocess.run(args, capture_output=True, text=True, env=_hooked("INT", 30),
                       timeout=120)
    assert r.returncode == 130 and "Traceback" not in r.stderr
    from vsvision.studies.runner import read_results

    assert not [x for x in read_results(out / "results.csv") if x["status"] == "interrupted"]
    r = subprocess.run(args, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    rows = read_results(out / "results.csv")
    assert len(rows) == 10 and all(x["status"] in ("completed", "diverged") for x in rows)
    no_tmp(out)


def test_ctrl_c_on_a_process_pool_study_exits(tmp_path):
    """Ctrl-C (to the whole process group, as a terminal sends it) on a study running in a
    process pool: the workers are stopped and the study exits 130 at once, its finished rows
    kept."""
    import os
    import signal
    import time

    out = tmp_path / "p"
    proc = subprocess.Popen([sys.executable, "-m", "vsvision", "study", "anisotropy",
                             "--renderer", "pybullet", "--out", str(out), "-q"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    deadline = time.time() + 90
    while not (out / "results.csv").exists() and time.time() < deadline:
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGINT)
    try:
        _, err = proc.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        pytest.fail("the study hung after Ctrl-C")
    assert proc.returncode == 130 and "Traceback" not in err, err
    assert (out / "results.csv").read_text().startswith("id,")
    no_tmp(out)


def test_children_die_with_a_killed_parent(tmp_path):
    """SIGKILL of a rendered run: the figure process and the render helper go with it."""
    import os
    import signal
    import time

    proc = subprocess.Popen([sys.executable, "-m", "vsvision", "run", "helix", "--out",
                             str(tmp_path / "k"), "--set", "timing.duration_s=600",
                             "--set", "motion.vz_m_s=0.0", "-q"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(2.5)

    def children(pid: int) -> list[int]:
        out = subprocess.run(["ps", "-o", "pid=", "--ppid", str(pid)], capture_output=True,
                             text=True).stdout.split()
        return [int(p) for p in out]

    kids = children(proc.pid)
    assert kids, "the run has its helper processes"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=10)
    deadline = time.time() + 10
    while time.time() < deadline and any(os.path.exists(f"/proc/{k}") and
                                         "zombie" not in open(f"/proc/{k}/status").read()
                                         for k in kids):
        time.sleep(0.2)
    alive = [k for k in kids if os.path.exists(f"/proc/{k}")
             and "zombie" not in open(f"/proc/{k}/status").read()]
    assert not alive, alive


def test_long_runs_are_bounded_and_huge_ones_refused(tmp_path):
    """A long run finishes (the path metric is linear in its length; the watchdog is the
    timeout, not a speed bound); one whose steps would not fit in memory is refused before
    anything is allocated."""
    r = vsvision("run", "helix", "--renderer", "analytic", "--out", str(tmp_path / "l"), "-q",
                 "--set", "timing.duration_s=900", "--set", "motion.vz_m_s=0.0", timeout=300)
    assert r.returncode == 0, r.stderr
    assert json.loads((tmp_path / "l" / "metrics.json").read_text())["steps"] == 22501
    r = vsvision("run", "helix", "--renderer", "analytic", "--out", str(tmp_path / "h"),
                 "--set", "timing.duration_s=3600", "--set", "timing.frame_period_s=1e-6",
                 "--set", "timing.field_offset_s=0.0", "--set", "timing.latency_s=0.0")
    assert r.returncode == 2 and "more than half this machine's memory" in one_line(r)
    assert not (tmp_path / "h").exists()


def test_the_path_metric_with_a_window_equals_the_whole_path_near_the_schedule():
    from vsvision.servo.metrics import distance_to_path

    t = np.linspace(0, 20, 501)
    path = np.stack([0.1 * np.cos(t), 0.1 * np.sin(t), 0.01 * t], axis=1)
    pts = path + np.random.default_rng(0).normal(0, 1e-3, path.shape)
    np.testing.assert_array_equal(distance_to_path(pts, path, 50), distance_to_path(pts, path))


def test_a_truncated_video_says_what_it_could_not_decode(inputs):
    import cv2

    frames = np.load(inputs / "good.npy")
    path = inputs / "v.avi"
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 25.0, (512, 256), False)
    if not w.isOpened():
        pytest.skip("OpenCV cannot write MJPG here")
    for k in range(20):
        w.write(frames[k % len(frames)])
    w.release()
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    r = vsvision("extract", str(path), "--out", str(inputs / "v.csv"))
    cap = cv2.VideoCapture(str(path))
    announced = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
    cap.release()
    if announced <= 10:
        pytest.skip("this OpenCV build announces only the frames it can read")
    assert r.returncode == 0 and "could not be decoded" in one_line(r)
    assert "warning" in r.stderr and (inputs / "v.csv").exists()


# ---- Dask: every wait bounded, finished rows kept, one line

def test_dask_addresses_that_are_no_scheduler(tmp_path):
    import socket
    import threading

    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    port = srv.getsockname()[1]
    stop = threading.Event()

    def accept_and_ignore():                 # accepts connections, never speaks dask
        srv.settimeout(0.2)
        held = []
        while not stop.is_set():
            try:
                held.append(srv.accept()[0])
            except OSError:
                pass

    t = threading.Thread(target=accept_and_ignore, daemon=True)
    t.start()
    try:
        r = vsvision("study", "latency", "--quick", "--out", str(tmp_path / "a"), "--dask",
                     f"tcp://127.0.0.1:{port}", "--dask-timeout", "2", timeout=60)
        assert r.returncode == 2 and "no dask scheduler answered" in one_line(r)
    finally:
        stop.set()
        srv.close()
    r = vsvision("study", "latency", "--quick", "--out", str(tmp_path / "b"), "--dask",
                 "http://localhost:8786")
    assert r.returncode == 2 and "not a scheduler address" in one_line(r)


def _specs(n):
    from vsvision.studies.runner import RunSpec

    return [RunSpec(f"r{i}", "helix", {"timing.duration_s": 2.0}, i, "analytic", {"i": i})
            for i in range(n)]


def test_dask_without_workers_ends_with_one_line(tmp_path):
    distributed = pytest.importorskip("distributed")
    from vsvision.studies.dask_exec import ExecutorError
    from vsvision.studies.runner import run_study

    with distributed.LocalCluster(n_workers=0, processes=False,
                                  dashboard_address=None) as cluster, \
            pytest.raises(ExecutorError, match="no worker for 2 s"):
        run_study(_specs(2), tmp_path, "dask", dask_address=cluster.scheduler_address,
                  progress=False, dask_timeout_s=2.0)


def test_dask_workers_lost_mid_study_keep_the_finished_rows(tmp_path):
    """The workers go away after some rows: the study ends in one line (exit 1's error), its
    finished rows kept; a rerun on a cluster with workers resumes and completes it."""
    distributed = pytest.importorskip("distributed")
    import threading

    from vsvision.studies.dask_exec import ExecutorError
    from vsvision.studies.runner import read_results, run_study

    specs = _specs(12)
    two = threading.Event()
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        def leave():                           # the workers leave after two rows
            two.wait(60)
            cluster.scale(0)

        t = threading.Thread(target=leave, daemon=True)
        t.start()
        seen = []

        def on_row(row):
            seen.append(row["id"])
            if len(seen) == 2:
                two.set()

        with pytest.raises(ExecutorError, match="no worker|worker gone"):
            run_study(specs, tmp_path, "dask", dask_address=cluster.scheduler_address,
                      progress=False, on_row=on_row, dask_timeout_s=2.0)
    kept = read_results(tmp_path / "results.csv")
    assert 2 <= len(kept) < 12
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        rows = run_study(specs, tmp_path, "dask", dask_address=cluster.scheduler_address,
                         progress=False, dask_timeout_s=10.0)
    assert len(rows) == 12 and all(r["status"] == "completed" for r in rows)


@pytest.mark.parametrize("sig, code", [("INT", 130), ("TERM", 143)])
def test_an_interrupt_while_outputs_are_written_loses_nothing_written(tmp_path, sig, code):
    """The signal arrives while metrics.json is being written: the files written before it
    are whole, the one being written is not half there, no temporary file is left."""
    import os

    out = tmp_path / "w"
    env = {**os.environ, "VSVISION_TEST_SIGNAL": sig,
           "VSVISION_TEST_SIGNAL_ON_WRITE": "metrics.json"}
    r = subprocess.run([sys.executable, "-m", "vsvision", "run", "helix", "--renderer",
                        "analytic", "--out", str(out), "--set", "timing.duration_s=1.0"],
                       capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == code and "Traceback" not in r.stderr, r.stderr
    with np.load(out / "log.npz") as z:
        assert len(z["t"]) == 26
    assert "[run]" in (out / "config.toml").read_text()
    assert not (out / "metrics.json").exists()
    no_tmp(out)


def test_an_interrupt_inside_a_compiled_kernel_is_an_interruption(monkeypatch):
    """Ctrl-C while numba code runs reaches Python as a SystemError chaining the
    KeyboardInterrupt: the loop ends 'interrupted' with its log, not as a crash."""
    from vsvision.errors import interrupted_by
    from vsvision.servo import controller
    from vsvision.servo.plants import run_on_plant
    from vsvision.servo.setup import load_setup

    def kernel_interrupted(self, k, *a, **kw):
        if k == 7:
            try:
                raise KeyboardInterrupt
            except KeyboardInterrupt as inner:
                raise SystemError("<built-in function> returned a result with an exception "
                                  "set") from inner
        return original(self, k, *a, **kw)

    original = controller.TrackingController.command
    monkeypatch.setattr(controller.TrackingController, "command", kernel_interrupted)
    log, _ = run_on_plant(load_setup("helix", {"timing.duration_s": 1.0}), "analytic", 0)
    assert log.status == "interrupted" and log.n == 7
    assert interrupted_by(SystemError("x")) is None


def test_dask_killed_worker_and_lost_scheduler_are_one_line(tmp_path):
    """A run that kills its workers (KilledWorker) and a scheduler lost mid-study each end the
    study with one ExecutorError line, not a traceback."""
    import os
    import threading

    distributed = pytest.importorskip("distributed")
    from vsvision.studies.dask_exec import ExecutorError, iter_dask
    from vsvision.studies.runner import RunSpec, run_one

    specs = [RunSpec(f"r{i}", "helix", {"timing.duration_s": 1.0}, i, "analytic", {})
             for i in range(4)]
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        def crash(spec):
            return os._exit(3) if spec.id == "r1" else run_one(spec)

        with pytest.raises(ExecutorError, match="KilledWorker") as err:
            list(iter_dask(crash, specs, cluster.scheduler_address, 20.0))
        assert "\n" not in str(err.value)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        rows = []

        def lose_scheduler():
            cluster.sync(cluster.scheduler.close)

        with pytest.raises(ExecutorError, match="scheduler|cancelled"):
            for row in iter_dask(run_one, specs, cluster.scheduler_address, 5.0):
                rows.append(row)
                if len(rows) == 1:
                    threading.Thread(target=lose_scheduler, daemon=True).start()
        assert len(rows) >= 1
