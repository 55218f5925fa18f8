"""
Faults of the command line and the experiment pipeline, made as a user meets them: processes killed (``SIGTERM``,
``kill -9``), two processes at once on one folder or one study, a disk that fills up. Every process is real (``python
-m sb3_pip``), trains a few dozen steps, and is killed or waited for within the test.

The tuning cases run against a real PostgreSQL server that the test starts in a temporary folder and stops: the
``pgserver`` package's (``pip install pgserver``, part of the ``dev`` extra), or the machine's ``initdb`` and
``pg_ctl`` where pgserver is missing; they are skipped, with the reason, where neither is there.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
import warnings
from collections.abc import Iterator
from pathlib import Path

import optuna
import pytest
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from sb3_pip import PIP
from sb3_pip.experiments import zoo_runs
from sb3_pip.experiments.specs import AlgoConfig, RunSpec
from sb3_pip.utils.files import remove_stale_temp_files, temp_path, write_atomically
from sb3_pip.utils.processes import FolderLock, FolderLocked, pid_alive, terminate_on_signals
from sb3_pip.zoo.exp_manager import checkpoint_files

GRID = "ContinuousGridWorld-v0"
ENV = {**os.environ, "MPLBACKEND": "Agg", "PYTHONUNBUFFERED": "1", "OMP_NUM_THREADS": "1"}
TIMEOUT = 120
# PIP acting at random (no planning, no model fitted) in a few dozen steps: the bridge's machinery, not learning
RANDOM_PIP = ["--algo", "pip", "--env", GRID, "--eval-freq", "-1", "-params", "learning_starts:100000"]


def command(*args: str) -> list[str]:
    return [sys.executable, "-m", "sb3_pip", *args]


def sb3_pip(*args: str, cwd: Path) -> str:
    """``python -m sb3_pip ARGS`` in ``cwd``; its output, asserting it succeeded."""
    result = subprocess.run(
        command(*args), cwd=cwd, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=TIMEOUT
    )
    assert result.returncode == 0, f"sb3-pip {' '.join(args)} failed:\n{result.stdout[-6000:]}"
    return result.stdout


def wait_for(condition, what: str, timeout: float = TIMEOUT, process: subprocess.Popen | None = None) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if process is not None and process.poll() is not None:
            pytest.fail(f"the process ended (status {process.returncode}) before {what}")
        if time.monotonic() > deadline:
            pytest.fail(f"no {what} after {timeout} s")
        time.sleep(0.05)


def descendants(pid: int) -> list[int]:
    """The live descendants of a process (Linux: from /proc)."""
    children: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2 :].split()
        if fields[0] != "Z":
            children.setdefault(int(fields[1]), []).append(int(entry.name))
    found, todo = [], [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            found.append(child)
            todo.append(child)
    return found


def cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""


def kill_all(pids: list[int]) -> None:
    for pid in pids:
        if pid_alive(pid):
            os.kill(pid, signal.SIGKILL)


needs_proc = pytest.mark.skipif(not Path("/proc/self/stat").is_file(), reason="reads processes from /proc (Linux)")


# --- two trainings into one -f folder ----------------------------------------------------------------------------

# Both processes choose their run number (rl-zoo's ExperimentManager, SB3's TensorBoard logger), then wait for each
# other before going on: the window in which each chose a number the other has not created yet, made certain.
BARRIER = textwrap.dedent(
    """
    import os, sys, time
    import rl_zoo3.exp_manager, stable_baselines3.common.utils

    def barrier(name):
        open(os.path.join("barrier", f"{name}.{os.getpid()}"), "w").close()
        deadline = time.monotonic() + 60
        while len([f for f in os.listdir("barrier") if f.startswith(name + ".")]) < 2 and time.monotonic() < deadline:
            time.sleep(0.02)

    def after(module, name):
        chosen = getattr(module, "get_latest_run_id")
        def get_latest_run_id(*args):
            run_id = chosen(*args)
            barrier(name)
            return run_id
        setattr(module, "get_latest_run_id", get_latest_run_id)

    after(rl_zoo3.exp_manager, "log")
    after(stable_baselines3.common.utils, "tensorboard")
    from sb3_pip.cli import main
    sys.exit(main(sys.argv[1:]))
    """
)


@needs_proc
@pytest.mark.slow
def test_two_trainings_into_one_folder_get_a_run_folder_each(tmp_path):
    (tmp_path / "barrier").mkdir()
    args = ["train", *RANDOM_PIP, "-n", "45", "-f", "shared", "-tb", "tb", "--log-interval", "1"]
    processes = []
    for seed in (0, 1):
        with open(tmp_path / f"seed{seed}.log", "w") as log:
            processes.append(
                subprocess.Popen(
                    [sys.executable, "-c", BARRIER, *args, "--seed", str(seed)],
                    cwd=tmp_path,
                    env=ENV,
                    stdout=log,
                    stderr=subprocess.STDOUT,
                )
            )
    for process in processes:
        process.wait(TIMEOUT)
    outputs = [(tmp_path / f"seed{seed}.log").read_text() for seed in (0, 1)]
    assert [p.returncode for p in processes] == [0, 0], outputs
    runs = sorted((tmp_path / "shared" / "pip").iterdir())
    assert [run.name for run in runs] == [f"{GRID}_1", f"{GRID}_2"]
    seeds = set()
    for run in runs:
        monitor = (run / "0.monitor.csv").read_text().splitlines()
        assert monitor[0].startswith("#") and monitor[1] == "r,l,t" and len(monitor) == 2 + 3  # 3 episodes of 15 steps
        assert all(line.count(",") == 2 for line in monitor[2:])
        seeds.add((run / GRID / "command.txt").read_text().split("--seed ")[1].split()[0])
    assert seeds == {"0", "1"}
    # and a TensorBoard run each, each recorded by its own run folder
    tb_runs = sorted(p.name for p in (tmp_path / "tb" / GRID).iterdir())
    assert tb_runs == ["PIP_1", "PIP_2"]
    assert {(run / "tensorboard_run.txt").read_text().strip() for run in runs} == {
        str(tmp_path / "tb" / GRID / name) for name in tb_runs
    }


# --- temporary files of checkpoints killed while saving ------------------------------------------------------------


def _ended_pid() -> int:
    process = subprocess.Popen([sys.executable, "-c", "pass"])
    process.wait()
    return process.pid


@pytest.mark.slow
def test_stale_temp_files_are_removed_when_a_run_starts_in_their_folder(tmp_path):
    killed = tmp_path / "logs" / "pip" / f"{GRID}_1"
    killed.mkdir(parents=True)
    host = os.uname().nodename
    dead, live = _ended_pid(), os.getpid()
    stale = [killed / f"rl_model_60_steps.{end}.tmp-{host}-{dead}" for end in ("zip", "pkl")]
    kept = [
        killed / f"rl_model_120_steps.zip.tmp-{host}-{live}",  # a live process is writing it
        killed / f"rl_model_120_steps.zip.tmp-another-host-{dead}",  # a process of another machine: not ours to judge
        killed / "notes.tmp",
    ]
    for path in stale + kept:
        path.write_bytes(b"x" * 1000)
    out = sb3_pip("train", *RANDOM_PIP, "-n", "15", cwd=tmp_path)
    assert "Removed 2 temporary files of checkpoints killed while saving" in out
    assert not any(path.exists() for path in stale) and all(path.exists() for path in kept)
    assert (tmp_path / "logs" / "pip" / f"{GRID}_2" / f"{GRID}.zip").is_file()


def test_remove_stale_temp_files_skips_missing_folders(tmp_path):
    assert remove_stale_temp_files(tmp_path / "missing") == [] and remove_stale_temp_files(tmp_path) == []


def test_a_full_disk_while_saving_keeps_the_previous_file(tmp_path):
    path = tmp_path / "rl_model_60_steps.zip"
    path.write_bytes(b"previous")

    def write_until_the_disk_is_full(file) -> None:
        file.write(b"half of a new checkpoint")
        raise OSError(errno.ENOSPC, "No space left on device")

    with pytest.raises(OSError, match="No space left"):
        write_atomically(path, write_until_the_disk_is_full, mode="wb")
    assert path.read_bytes() == b"previous"
    assert [p.name for p in tmp_path.iterdir()] == [path.name]  # no temporary file left behind


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full, a device every write to fails as on a full disk")
@pytest.mark.parametrize("what", ["model", "policy", "dynamics model"])
def test_a_full_disk_while_saving_a_model_its_policy_or_its_dynamics_model_names_the_file(what, tmp_path):
    model = PIP("MlpPolicy", GRID, learning_starts=100, policy_kwargs=dict(net_arch=[8]))
    save = {"model": model.save, "policy": model.policy.save, "dynamics model": model.save_dynamics}[what]
    path = tmp_path / "saved.zip"
    path.write_bytes(b"previous")
    temp_path(path).symlink_to("/dev/full")  # the file the save writes before renaming it: as if the disk were full
    # the OS's error, naming the file (torch's own file writer says RuntimeError "[enforce fail at inline_container.cc]")
    with pytest.raises(OSError, match=f"Cannot save the {what} to {str(path)!r}: No space left on device") as raised:
        save(path)
    assert raised.value.errno == errno.ENOSPC
    assert path.read_bytes() == b"previous"
    assert [p.name for p in tmp_path.iterdir()] == [path.name]  # no temporary file left behind


# --- resuming one checkpoint twice ---------------------------------------------------------------------------------


def event_steps(run_dir: Path) -> list[list[int]]:
    """The steps of ``rollout/ep_rew_mean`` in each event file of a TensorBoard run, oldest file first."""
    steps = []
    for path in sorted(run_dir.glob("events.out.tfevents.*"), key=lambda p: p.stat().st_mtime_ns):
        accumulator = EventAccumulator(str(path), size_guidance={"scalars": 0})
        accumulator.Reload()
        steps.append([event.step for event in accumulator.Scalars("rollout/ep_rew_mean")])
    return steps


def kill_after_a_checkpoint(tmp_path: Path, args: list[str], run: Path) -> tuple[Path, int]:
    """Train until a checkpoint is written, ``kill -9``; the newest checkpoint and its step."""
    with open(tmp_path / "killed.log", "w") as log:
        process = subprocess.Popen(command(*args, "-n", "100000"), cwd=tmp_path, env=ENV, stdout=log, stderr=subprocess.STDOUT)
    try:
        wait_for(lambda: any(run.glob("rl_model_*_steps.zip")), "checkpoint", process=process)
    finally:
        process.kill()
        process.wait()
    steps, checkpoint = max((checkpoint_files(path)[0], path) for path in run.glob("rl_model_*_steps.zip"))
    return checkpoint, steps


@pytest.mark.slow
def test_resuming_a_checkpoint_twice_goes_to_a_new_tensorboard_run(tmp_path):
    args = [
        "train", *RANDOM_PIP, "buffer_size:1000", "-tb", "tb", "--log-interval", "1", "--save-freq", "30",
        "--save-replay-buffer",
    ]  # fmt: skip
    checkpoint, n = kill_after_a_checkpoint(tmp_path, args, tmp_path / "logs" / "pip" / f"{GRID}_1")
    resume = [*args, "-n", str(n + 30), "-i", str(checkpoint.relative_to(tmp_path))]
    first = sb3_pip(*resume, cwd=tmp_path)
    tb = tmp_path / "tb" / GRID
    assert f"Continuing TensorBoard run {tb / 'PIP_1'}" in first
    second = sb3_pip(*resume, cwd=tmp_path)
    assert f"already holds steps after {n}" in second and f"New TensorBoard run {tb / 'PIP_2'} from step {n}" in second
    # PIP_1: the killed run and the first resume; PIP_2: the second resume alone, from the checkpoint on
    assert sorted(p.name for p in tb.iterdir()) == ["PIP_1", "PIP_2"]
    killed, resumed = event_steps(tb / "PIP_1")
    assert max(killed) >= n and resumed == [n + 15, n + 30]
    assert event_steps(tb / "PIP_2") == [[n + 15, n + 30]]
    second_run = tmp_path / "logs" / "pip" / f"{GRID}_3"
    assert (second_run / "tensorboard_run.txt").read_text().strip() == str(tb / "PIP_2")
    # the second history goes on where it is: its newest checkpoint resumes into PIP_2
    third = sb3_pip(*args, "-n", str(n + 45), "-i", str(second_run / f"rl_model_{n + 30}_steps.zip"), cwd=tmp_path)
    assert f"Continuing TensorBoard run {tb / 'PIP_2'}" in third


# --- sb3-pip reproduce killed -------------------------------------------------------------------------------------


def reproduce_args(seeds: int, jobs: int) -> list[str]:
    return [
        "reproduce", "--algos", "cacla", "--envs", GRID, "--seeds", str(seeds), "--jobs", str(jobs),
        "--episodes", "100000", "--eval-every", "100000", "--eval-episodes", "1", "--log-folder", "runs", "--out", "out",
    ]  # fmt: skip


def trainings(pid: int) -> list[int]:
    return [child for child in descendants(pid) if " -m sb3_pip train " in cmdline(child)]


KILLS = [(signal.SIGTERM, 1), (signal.SIGKILL, 1), (signal.SIGTERM, 2), (signal.SIGKILL, 2)]


@needs_proc
@pytest.mark.parametrize(("signum", "jobs"), KILLS, ids=[f"{signal.Signals(s).name}-{j}-jobs" for s, j in KILLS])
@pytest.mark.slow
def test_killing_reproduce_ends_its_trainings(tmp_path, signum, jobs):
    with open(tmp_path / "reproduce.log", "w") as log:
        process = subprocess.Popen(
            command(*reproduce_args(jobs, jobs)), cwd=tmp_path, env=ENV, stdout=log, stderr=subprocess.STDOUT
        )
    children: list[int] = []
    try:
        # each training has started writing its run (its monitor file) when the signal comes
        def started() -> bool:
            children[:] = trainings(process.pid)
            return len(children) == jobs and len(list((tmp_path / "runs").rglob("0.monitor.csv"))) == jobs

        wait_for(started, f"{jobs} trainings", process=process)
        everything = descendants(process.pid)
        process.send_signal(signum)
        process.wait(30)
        deadline = time.monotonic() + 15
        while any(pid_alive(pid) for pid in everything) and time.monotonic() < deadline:
            time.sleep(0.05)
        left = [f"{pid}: {cmdline(pid)}" for pid in everything if pid_alive(pid)]
        assert not left, f"still running 15 s after {signal.Signals(signum).name} of reproduce: {left}"
        if signum == signal.SIGTERM:
            assert process.returncode == 128 + signum, (tmp_path / "reproduce.log").read_text()[-3000:]
    finally:
        process.kill()
        process.wait()
        kill_all(descendants(process.pid) + children)


# --- a rerun of a run folder in use -------------------------------------------------------------------------------


def zoo_spec(folder: Path) -> RunSpec:
    return RunSpec(
        algo="cacla",
        env_id=GRID,
        seed=0,
        episodes=2,
        eval_every=1,
        eval_episodes=1,
        config=AlgoConfig("cacla"),
        result_file=folder / "done.json",
        trainer="zoo",
    )


# A run's process, and its training child left behind when it is killed: the child holds the folder's lock.
ORPHAN = textwrap.dedent(
    """
    import subprocess, sys, time
    from sb3_pip.utils.processes import FolderLock

    lock = FolderLock(sys.argv[1]).acquire()
    child = subprocess.Popen(
        [sys.executable, "-c", "import time; time.sleep(120)"],
        pass_fds=(lock.fileno,), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )
    lock.record(train_pid=child.pid)
    print(child.pid, flush=True)
    """
)


@pytest.mark.slow
def test_a_rerun_refuses_a_run_folder_that_a_live_process_writes(tmp_path, monkeypatch):
    folder = tmp_path / "runs" / "cacla" / GRID / "seed0"
    folder.mkdir(parents=True)
    (folder / "written-by-the-orphan.txt").write_text("still being written")
    holder = subprocess.run(
        [sys.executable, "-c", ORPHAN, str(folder / zoo_runs.LOCK_FILE)], env=ENV, capture_output=True, text=True, check=True
    )
    orphan = int(holder.stdout)
    try:
        assert pid_alive(orphan)  # its parent has ended, the training goes on
        with pytest.raises(FolderLocked, match=rf"in use by a live process \(pid \d+, train_pid {orphan} on "):
            zoo_runs.train(zoo_spec(folder))
        assert (folder / "written-by-the-orphan.txt").is_file()
    finally:
        os.kill(orphan, signal.SIGKILL)
    wait_for(lambda: not pid_alive(orphan), "end of the orphan")
    # the holder is gone: the rerun empties the folder and trains (here a command that saves nothing)
    monkeypatch.setattr(zoo_runs, "command", lambda spec: [sys.executable, "-c", "print('training')"])
    with pytest.raises(RuntimeError, match="exit 0: see"):
        zoo_runs.train(zoo_spec(folder))
    assert sorted(p.name for p in folder.iterdir()) == [zoo_runs.LOCK_FILE, "train.log"]
    assert (folder / "train.log").read_text() == "training\n"
    holder = json.loads((folder / zoo_runs.LOCK_FILE).read_text())
    assert holder["pid"] == os.getpid() and not pid_alive(holder["train_pid"])


def test_folder_lock_is_exclusive_and_released(tmp_path):
    path = tmp_path / "run.lock"
    with FolderLock(path):
        with pytest.raises(FolderLocked, match=f"pid {os.getpid()}"):
            FolderLock(path).acquire()
    with FolderLock(path):  # released on leaving the block
        pass


def test_terminate_on_signals_raises_system_exit_and_restores_the_handler():
    previous = signal.getsignal(signal.SIGTERM)
    with pytest.raises(SystemExit) as exit_, terminate_on_signals():
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5)
    assert exit_.value.code == 128 + signal.SIGTERM
    assert signal.getsignal(signal.SIGTERM) is previous
    # an ignored signal stays ignored (nohup)
    previous = signal.signal(signal.SIGHUP, signal.SIG_IGN)
    try:
        with terminate_on_signals():
            assert signal.getsignal(signal.SIGHUP) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGHUP, previous)


# --- tuning on a PostgreSQL database ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def postgresql(tmp_path_factory) -> Iterator[str]:
    """The URL of a fresh PostgreSQL server (pgserver's, else the machine's initdb), stopped after the module."""
    folder = tmp_path_factory.mktemp("postgresql")
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="XDG_RUNTIME_DIR")  # platformdirs, imported by pgserver
        try:
            import pgserver
        except ImportError:
            pgserver = None
    if pgserver is not None:
        server = pgserver.get_server(folder / "data", cleanup_mode="stop")
        try:
            yield server.get_uri()
        finally:
            server.cleanup()
        return
    initdb = shutil.which("initdb") or ("/usr/local/bin/initdb" if Path("/usr/local/bin/initdb").is_file() else None)
    if initdb is None:
        pytest.skip("no PostgreSQL server: install the pgserver package (pip install pgserver) or PostgreSQL's initdb")
    if os.geteuid() == 0:
        pytest.skip("PostgreSQL's initdb does not run as root: install the pgserver package (pip install pgserver)")
    pg_ctl = str(Path(initdb).with_name("pg_ctl"))
    data, socket_dir = folder / "data", folder / "socket"
    socket_dir.mkdir()
    subprocess.run([initdb, "-D", str(data), "-U", "postgres", "--auth=trust"], check=True, capture_output=True)
    options = f"-k {socket_dir} -c listen_addresses=''"
    subprocess.run([pg_ctl, "-D", str(data), "-o", options, "-l", str(folder / "log"), "-w", "start"], check=True)
    try:
        yield f"postgresql://postgres@/postgres?host={socket_dir}"
    finally:
        subprocess.run([pg_ctl, "-D", str(data), "-m", "immediate", "-w", "stop"], check=False)


def tuning_args(storage: str, study: str, *extra: str) -> list[str]:
    return [
        "train", *RANDOM_PIP, "-optimize", "--storage", storage, "--study-name", study, "--sampler", "random",
        "--no-optim-plots", "--n-evaluations", "1", "--eval-episodes", "1", *extra,
    ]  # fmt: skip


def database(url: str) -> str:
    pytest.importorskip("psycopg", reason="SQLAlchemy opens PostgreSQL through psycopg: pip install 'psycopg[binary]'")
    from sb3_pip.zoo.exp_manager import with_installed_driver

    return with_installed_driver(url)


@pytest.mark.slow
def test_two_workers_tune_one_postgresql_study(tmp_path, postgresql):
    url, study_name = database(postgresql), "two-workers"
    args = tuning_args(postgresql, study_name, "-n", "30", "--n-trials", "3")
    workers = []
    for seed in (1, 2):
        with open(tmp_path / f"worker{seed}.log", "w") as log:
            workers.append(
                subprocess.Popen(
                    command(*args, "--seed", str(seed)), cwd=tmp_path, env=ENV, stdout=log, stderr=subprocess.STDOUT
                )
            )
    for worker in workers:
        worker.wait(TIMEOUT)
    logs = [(tmp_path / f"worker{seed}.log").read_text() for seed in (1, 2)]
    assert [worker.returncode for worker in workers] == [0, 0], [log[-4000:] for log in logs]
    trials = optuna.load_study(study_name=study_name, storage=url).trials
    assert sorted(trial.number for trial in trials) == list(range(6))  # none lost, none counted twice
    assert {trial.state for trial in trials} == {optuna.trial.TrialState.COMPLETE}
    # each trial ran in one worker: its "Trial N finished" line is in one log
    finished = [{n for n in range(6) if f"Trial {n} finished" in log} for log in logs]
    assert finished[0] | finished[1] == set(range(6)) and not finished[0] & finished[1]
    assert len(finished[0]) == len(finished[1]) == 3


@pytest.mark.slow
def test_a_killed_workers_trial_is_failed_and_run_again(tmp_path, postgresql):
    url, study_name = database(postgresql), "killed-worker"
    heartbeat = ["--storage-heartbeat", "1"]
    with open(tmp_path / "killed.log", "w") as log:
        killed = subprocess.Popen(
            command(*tuning_args(postgresql, study_name, "-n", "100000", "--n-trials", "1", *heartbeat)),
            cwd=tmp_path,
            env=ENV,
            stdout=log,
            stderr=subprocess.STDOUT,
        )

    def running() -> bool:
        try:
            trials = optuna.load_study(study_name=study_name, storage=url).trials
        except KeyError:  # the study does not exist yet
            return False
        return [t.state for t in trials] == [optuna.trial.TrialState.RUNNING]

    try:
        wait_for(running, "running trial", process=killed)
        time.sleep(1.5)  # a heartbeat or two recorded
    finally:
        killed.kill()
        killed.wait()
    time.sleep(2)  # past the grace period (2 heartbeats) without one
    out = sb3_pip(*tuning_args(postgresql, study_name, "-n", "30", "--n-trials", "1", *heartbeat), cwd=tmp_path)
    trials = optuna.load_study(study_name=study_name, storage=url).trials
    assert [t.state for t in trials] == [optuna.trial.TrialState.FAIL, optuna.trial.TrialState.COMPLETE], out[-4000:]
    assert trials[1].params == trials[0].params and trials[1].system_attrs["failed_trial"] == 0


def test_storage_options_are_checked(tmp_path):
    result = subprocess.run(
        command("train", "--storage-heartbeat", "-1"), cwd=tmp_path, env=ENV, capture_output=True, text=True, check=False
    )
    assert result.returncode != 0 and "--storage-heartbeat takes a whole number >= 0, got '-1'" in result.stderr
