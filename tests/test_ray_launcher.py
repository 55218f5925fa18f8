"""
The Ray launcher on a real two-node Ray cluster on this machine (a head and a worker node, one CPU each, every component
on the loopback address): a tiny ``sb3-pip reproduce --launcher ray`` with the worker process of one run killed mid-run
gives every run once and the local launcher's ``results.json`` for the same seeds. Linux only (processes and sockets are
read from /proc).
"""

from __future__ import annotations

import argparse
import importlib.util
import ipaddress
import json
import os
import select
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from sb3_pip.experiments import AlgoConfig, LocalLauncher, RunSpec
from sb3_pip.experiments.arguments import add_launcher_arguments, make_launcher
from sb3_pip.experiments.ray_launcher import RayLauncher, portable
from tests.test_reproduce import TINY_CONFS

needs_ray = pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="needs Ray (the ray extra)")
on_linux = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads processes and sockets from /proc")

GRID = "ContinuousGridWorld-v0"
LOGS = ("local", "ray")  # the log folders of the two launchers
RUNS = ["--envs", GRID, "--algos", "pip-perfect", "cacla", "--seeds", "2", "--episodes", "10", "--eval-episodes", "1",
        "--bootstrap-reps", "200", "--conf", "pip=pip.yml", "--conf", "cacla=cacla.yml"]  # fmt: skip

# A head and a worker node as Ray's own test clusters start them (ray.cluster_utils), on 127.0.0.1, without token
# authentication (a throwaway cluster), the dashboard or usage reports; it prints the address and the raylets' ids and
# stops its nodes when its standard input closes.
CLUSTER = """
import json, sys
from ray.cluster_utils import Cluster
node = dict(node_ip_address="127.0.0.1", num_cpus=1, object_store_memory=100 * 2**20)
cluster = Cluster(initialize_head=True, enable_token_auth=False, head_node_args=dict(node, include_dashboard=False))
worker = cluster.add_node(**node)
raylet = lambda n: n.all_processes["raylet"][0].process.pid
print(json.dumps({"address": cluster.address, "head": raylet(cluster.head_node), "worker": raylet(worker)}), flush=True)
sys.stdin.read()
cluster.shutdown()
"""


# --- processes and sockets, from /proc -----------------------------------------------------------------------------------


def _stat(pid: int) -> list[str]:
    with open(f"/proc/{pid}/stat") as f:
        return f.read().rsplit(")", 1)[1].split()


def _alive(pid: int) -> bool:
    try:
        return _stat(pid)[0] != "Z"
    except OSError:
        return False


def _cmdline(pid: int) -> list[str]:
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            return f.read().decode().split("\0")[:-1]
    except OSError:
        return []


def _descendants(*roots: int) -> list[int]:
    parents = {}
    for name in os.listdir("/proc"):
        if name.isdigit():
            try:
                parents[int(name)] = int(_stat(int(name))[1])
            except OSError:
                pass
    found, frontier = [], list(roots)
    while frontier:
        root = frontier.pop()
        children = [pid for pid, parent in parents.items() if parent == root]
        found += children
        frontier += children
    return found


def _address(hex_address: str) -> ipaddress.IPv4Address | ipaddress.IPv6Address:
    """An address of /proc/net/tcp(6): 32-bit words in host (little-endian) order."""
    words = [bytes.fromhex(hex_address[i : i + 8])[::-1] for i in range(0, len(hex_address), 8)]
    address = ipaddress.ip_address(b"".join(words))
    return address.ipv4_mapped or address if isinstance(address, ipaddress.IPv6Address) else address


def _tcp_sockets(pids: list[int]) -> list[tuple[int, str, str, bool]]:
    """``(pid, local, remote, listening)`` of every TCP socket the processes hold."""
    inodes = {}
    for pid in pids:
        try:
            for fd in os.listdir(f"/proc/{pid}/fd"):
                link = os.readlink(f"/proc/{pid}/fd/{fd}")
                if link.startswith("socket:["):
                    inodes[link[8:-1]] = pid
        except OSError:
            pass
    sockets = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            fields = line.split()
            if fields[9] in inodes:
                (local, local_port), (remote, _) = (field.split(":") for field in fields[1:3])
                sockets.append(
                    (inodes[fields[9]], f"{_address(local)}:{int(local_port, 16)}", f"{_address(remote)}", fields[3] == "0A")
                )
    return sockets


def _off_loopback(sockets: list[tuple[int, str, str, bool]]) -> list[tuple[int, str, str, bool]]:
    def loopback(text: str) -> bool:
        return ipaddress.ip_address(text.rsplit(":", 1)[0]).is_loopback

    return [s for s in sockets if not loopback(s[1]) or (not s[3] and not loopback(s[2]))]


# --- the launcher's units -----------------------------------------------------------------------------------------------


def test_a_run_goes_to_the_cluster_with_absolute_paths_and_its_own_settings(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    config, result_file = AlgoConfig("cacla", "cacla.yml"), Path("logs/seed0/done.json")
    spec = RunSpec("cacla", GRID, 0, episodes=10, eval_every=1, eval_episodes=1, config=config, result_file=result_file,
                   trainer="zoo")  # fmt: skip
    shipped = portable(spec)
    assert shipped.result_file == tmp_path / "logs/seed0/done.json" and shipped.config.conf_file == str(tmp_path / "cacla.yml")
    assert shipped.identity() == spec.identity()  # its record says cacla.yml, as the driver asked
    assert "cacla.yml" in spec.identity()["args"]
    assert list(RayLauncher().launch(portable, [])) == []  # nothing to run: no cluster asked for
    with pytest.raises(ValueError, match="cpus_per_run"):
        RayLauncher(cpus_per_run=0)
    with pytest.raises(ValueError, match="max_retries"):
        RayLauncher(max_retries=-1)


@pytest.mark.slow
def test_ray_is_imported_only_when_a_launch_starts():
    code = (
        "import sys, sb3_pip.reproduce.command, sb3_pip.experiments.ray_launcher, sb3_pip.experiments.arguments; "
        "print('ray' in sys.modules)"
    )
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout == "False\n"


@needs_ray
def test_the_launcher_options(capsys):
    parser = argparse.ArgumentParser()
    parser.add_argument("--jobs", type=int, default=2)
    add_launcher_arguments(parser)
    local = make_launcher(parser, parser.parse_args([]))
    assert isinstance(local, LocalLauncher) and local.jobs == 2
    ray = make_launcher(parser, parser.parse_args(["--launcher", "ray", "--address", "auto"]))
    assert isinstance(ray, RayLauncher) and ray.address == "auto"
    with pytest.raises(SystemExit):
        make_launcher(parser, parser.parse_args(["--address", "auto"]))
    assert "--address is the Ray cluster's: pass --launcher ray too" in capsys.readouterr().err


# --- a reproduction on a two-node cluster, one run's worker killed --------------------------------------------------------


def _reproduce(cwd: Path, env: dict[str, str], *args: str) -> subprocess.Popen:
    command = [sys.executable, "-m", "sb3_pip", "reproduce", *RUNS, *args]
    return subprocess.Popen(command, cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _without_times(results: dict) -> dict:
    for row in results["rows"]:
        del row["metrics"]["wall_clock_min"]
    return {key: value for key, value in results.items() if key != "log_folder"}


@pytest.fixture
def cluster():
    """A two-node cluster, stopped and checked gone afterwards; its files in a short temporary folder (Ray's sockets are
    there, and a socket's path has at most 107 characters)."""
    ray_tmp = tempfile.mkdtemp(prefix="sb3-pip-ray-", dir="/tmp")
    env = {**os.environ, "RAY_TMPDIR": ray_tmp, "RAY_AUTH_MODE": "disabled", "RAY_USAGE_STATS_ENABLED": "0"}
    process = subprocess.Popen(
        [sys.executable, "-c", CLUSTER], env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
        start_new_session=True,
    )  # fmt: skip
    try:
        assert select.select([process.stdout], [], [], 180)[0], "the cluster did not start within 180 s"
        info = json.loads(process.stdout.readline())
        # Ray replaces a loopback address by the machine's own unless clusters are off (its setting for Windows and
        # macOS, where it leaves the loopback as given); a driver connects without starting a node, so it may be off
        info["env"] = {**env, "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0"}
        info["pid"] = process.pid
        yield info
    finally:
        nodes = _descendants(process.pid)
        process.stdin.close()
        try:
            process.wait(60)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
        deadline = time.monotonic() + 30
        while any(_alive(pid) for pid in nodes) and time.monotonic() < deadline:
            time.sleep(0.2)
        shutil.rmtree(ray_tmp, ignore_errors=True)
        assert not [pid for pid in nodes if _alive(pid)], "the cluster's processes outlived it"


@pytest.mark.slow
@needs_ray
@on_linux
def test_reproduce_on_a_ray_cluster_gives_the_local_results_with_a_worker_killed(tmp_path, cluster):
    for algo, text in TINY_CONFS.items():
        (tmp_path / f"{algo}.yml").write_text(text)
    start = time.monotonic()
    local = _reproduce(tmp_path, {**os.environ, "MPLBACKEND": "Agg"}, "--log-folder", "local", "--out", "local-out")
    local_output, _ = local.communicate(timeout=300)
    assert local.returncode == 0, local_output[-4000:]
    local_s = time.monotonic() - start

    start = time.monotonic()
    driver = _reproduce(
        tmp_path, {**cluster["env"], "MPLBACKEND": "Agg"}, "--launcher", "ray", "--address", cluster["address"],
        "--log-folder", "ray", "--out", "ray-out",
    )  # fmt: skip
    try:
        # the first run on the worker node: its Ray worker process (the task) and that one's `sb3-pip train`
        trainer = None
        while trainer is None and driver.poll() is None:
            trainer = next((pid for pid in _descendants(cluster["worker"]) if "train" in _cmdline(pid)[3:4]), None)
            time.sleep(0.1)
        assert trainer is not None, "no run started on the worker node"
        folder = Path(_cmdline(trainer)[_cmdline(trainer).index("-f") + 1])
        time.sleep(1.5)  # mid-run: the trainer is still importing or training
        worker = int(_stat(trainer)[1])
        assert _cmdline(worker)[0].startswith("ray::") and _alive(trainer) and not (folder / "done.json").exists()
        sockets = _tcp_sockets([cluster["pid"], driver.pid, *_descendants(cluster["pid"], driver.pid)])
        os.kill(worker, signal.SIGKILL)
        killed_at = time.time()
        output, _ = driver.communicate(timeout=300)
    finally:
        if driver.poll() is None:
            driver.kill()
    ray_s = time.monotonic() - start
    assert driver.returncode == 0, output[-6000:]
    print(f"local launcher {local_s:.0f} s; ray launcher, a worker killed {ray_s:.0f} s")

    # Ray listened and connected on the loopback only (the head, the worker node, their workers and the driver)
    assert any(listening for *_, listening in sockets) and not _off_loopback(sockets), sockets
    # the killed worker's run: its trainer went with it, and it was trained again from the start (one rl-zoo run folder)
    deadline = time.monotonic() + 15
    while _alive(trainer) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not _alive(trainer), "the killed worker's trainer outlived it"
    assert (folder / "done.json").stat().st_mtime > killed_at
    assert [p.name for p in (folder / folder.parts[-3].split("-")[0]).iterdir()] == [f"{GRID}_1"]
    # every run started and finished once, none failed
    runs = [(algo, seed) for algo in ("pip-perfect", "cacla") for seed in (0, 1)]
    for algo, seed in runs:
        name = f"{algo} {GRID} seed {seed}"
        assert output.count(f"started {name} ") == 1 and output.count(f"finished {name} in") == 1, output[-6000:]
    assert "FAILED" not in output and "trained 4 runs; failed 0" in output

    # the same records (but their times) and the same results.json (but the wall-clock times and the log folder)
    for algo, seed in runs:
        records = [json.loads((tmp_path / where / algo / GRID / f"seed{seed}" / "done.json").read_text()) for where in LOGS]
        for record in records:
            del record["wall_clock_s"], record["finished"]
        assert records[0] == records[1]
    results = [json.loads((tmp_path / out / "results.json").read_text()) for out in ("local-out", "ray-out")]
    assert _without_times(results[0]) == _without_times(results[1])
    assert len(results[0]["rows"]) == 2  # pip-perfect and cacla on the grid world

    # a run whose node writes nothing (its folder not on the head's disk): the head writes the record it returned; a run
    # whose settings cannot be computed (a zoo run with policy_kwargs) fails without stopping the others
    code = (
        "import sys; from dataclasses import replace; from pathlib import Path; "
        "from sb3_pip.experiments import AlgoConfig, RunSpec; from sb3_pip.experiments.ray_launcher import RayLauncher; "
        f"spec = RunSpec('cacla', {GRID!r}, 0, episodes=10, eval_every=1, eval_episodes=1, config=AlgoConfig('cacla'), "
        "result_file=Path('elsewhere/done.json')); "
        "bad = replace(spec, config=AlgoConfig('cacla', policy_kwargs={'net_arch': [8]}), trainer='zoo'); "
        "outcomes = RayLauncher(sys.argv[1]).launch(RunSpec.identity, [bad, spec]); "
        "print([(outcome.spec.trainer, outcome.error) for outcome in outcomes])"
    )
    command = [sys.executable, "-c", code, cluster["address"]]
    launched = subprocess.run(command, cwd=tmp_path, env=cluster["env"], capture_output=True, text=True, timeout=120)
    error = "ValueError: cacla ContinuousGridWorld-v0 seed 0: a zoo run takes policy_kwargs whole, in config.hyperparams"
    assert launched.stdout.strip().splitlines()[-1] == repr([("zoo", error), ("sb3", None)]), launched.stdout + launched.stderr
    assert json.loads((tmp_path / "elsewhere/done.json").read_text())["algo"] == "cacla"
