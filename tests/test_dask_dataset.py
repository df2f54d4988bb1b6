"""Datasets on Dask (issue 18): a worker killed mid-sample, an interrupted client, an fsspec target,
a sample that always fails.  Real LocalClusters of worker processes, real Blender samples (tiny
depth scenes), files compared byte for byte with a serial run."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from conftest import run_cli, sigint_as_in_a_terminal

distributed = pytest.importorskip("distributed")

TINY = ["--layout", "slab", "--param", "bars_x=3", "--param", "bars_y=3", "--param", "chairs=false",
        "--mode", "depth", "--no-images", "--views", "4", "--resolution", "160x120", "--distance", "0.45-0.55"]
COUNT = 4


def _data_files(folder: Path) -> dict[str, bytes]:
    """Every file of the dataset but the timings (metrics.json), by relative path."""
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file() and p.name != "metrics.json"}


@pytest.fixture(scope="module")
def serial(tmp_path_factory) -> Path:
    """The reference: one sample at a time, on this machine."""
    out = tmp_path_factory.mktemp("serial") / "d"
    result = run_cli("dataset", *TINY, "--count", str(COUNT), "--out", str(out))
    assert result.returncode == 0, result.stderr
    return out


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0") as c, \
            distributed.Client(c) as client:
        yield c, client


def _children(pid: int) -> list[int]:
    """The processes whose parent is ``pid`` (Linux /proc)."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                found.append(int(entry.name))
    return found


def _dataset_process(*args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "rebar_synth", "dataset", *TINY, *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, preexec_fn=sigint_as_in_a_terminal,
                            env=dict(os.environ, PYTHONUNBUFFERED="1"))


def _wait_for(condition, seconds: float = 240.0):
    deadline = time.time() + seconds
    while time.time() < deadline:
        found = condition()
        if found:
            return found
        time.sleep(0.1)
    raise AssertionError("timed out waiting")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="finds the worker's Blender in /proc")
def test_a_worker_killed_mid_sample_is_replaced_and_the_dataset_equals_a_serial_one(serial, cluster, tmp_path):
    local_cluster, client = cluster
    out = tmp_path / "d"
    process = _dataset_process("--count", str(COUNT), "--executor", "dask", "--scheduler",
                               local_cluster.scheduler_address, "--out", str(out))
    pids = client.run(os.getpid)

    def busy_worker_with_its_sample():
        for address, keys in client.processing().items():
            if keys and address in pids and _children(pids[address]):
                return address, _children(pids[address])
        return None

    address, samples = _wait_for(busy_worker_with_its_sample)
    os.kill(pids[address], signal.SIGKILL)  # the worker, while its Blender makes a sample
    _, stderr = process.communicate(timeout=300)
    assert process.returncode == 0, stderr
    assert not any(Path(f"/proc/{pid}").exists() for pid in samples)  # its Blender went with it
    assert _data_files(out) == _data_files(serial)
    assert not list((out / "samples").glob(".*"))  # no staging folder left
    document = json.loads((out / "dataset.json").read_text())
    assert [s["status"] for s in document["samples"]] == ["ok"] * COUNT


def test_an_interrupted_client_resumes_with_only_the_missing_samples(serial, tmp_path):
    out = tmp_path / "d"
    args = ("--count", str(COUNT), "--executor", "dask", "--cluster", "local", "--workers", "2", "--out", str(out))
    process = _dataset_process(*args)
    _wait_for(lambda: list((out / "markers").glob("*.json")) if (out / "markers").is_dir() else None)
    process.send_signal(signal.SIGINT)
    _, stderr = process.communicate(timeout=300)
    assert process.returncode == 130, stderr
    kept = {p.name: p.stat().st_mtime_ns for p in (out / "markers").glob("*.json")}
    assert 1 <= len(kept) < COUNT and not (out / "dataset.json").exists()
    assert sorted(p.name for p in (out / "samples").iterdir() if not p.name.startswith(".")) == sorted(
        Path(name).stem for name in kept)  # only marked samples are in the dataset
    again = run_cli("dataset", *TINY, *args)
    assert again.returncode == 0, again.stderr
    assert f"resuming: {len(kept)} of {COUNT} samples are complete (marked); making the other {COUNT - len(kept)}" \
        in again.stderr
    assert {name: (out / "markers" / name).stat().st_mtime_ns for name in kept} == kept  # not made again
    assert _data_files(out) == _data_files(serial)
    assert [s["name"] for s in json.loads((out / "dataset.json").read_text())["samples"]] == [
        f"{k:06d}" for k in range(COUNT)]


def test_an_fsspec_target_gets_whole_samples_and_index_files_from_the_markers(serial):
    import fsspec

    from rebar_synth.pipeline.dataset import run_dataset
    from rebar_synth.pipeline.executors import ExecutorOptions

    fs = fsspec.filesystem("memory")
    root = "/rs-dask-test"
    fs.makedirs(f"{root}/samples/000001", exist_ok=True)  # what a worker killed mid-upload leaves
    fs.pipe_file(f"{root}/samples/000001/spec.json", b"{}")
    fs.pipe_file(f"{root}/samples/.000000.partial-dead/points.ply", b"half")
    seen_incomplete, stop = [], threading.Event()

    def watch():  # while it runs: every marked sample has all its files, at their sizes
        while not stop.is_set():
            for path in fs.glob(f"{root}/markers/*.json"):
                marker = json.loads(fs.cat_file(path))
                folder = f"{root}/samples/{marker['name']}"
                if any(not fs.exists(f"{folder}/{name}") or fs.size(f"{folder}/{name}") != size
                       for name, size in marker["files"].items()):
                    seen_incomplete.append(marker["name"])
            time.sleep(0.05)

    watcher = threading.Thread(target=watch)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False, dashboard_address=":0") as c:
        watcher.start()
        try:
            document = run_dataset(f"memory://{root}", 2, 0, TINY, show_progress=False,
                                   executor=ExecutorOptions.from_arguments("dask", scheduler=c.scheduler_address))
        finally:
            stop.set()
            watcher.join()
    assert seen_incomplete == [] and [s["status"] for s in document["samples"]] == ["ok", "ok"]
    assert not fs.glob(f"{root}/samples/.*")  # the dead upload is gone
    reference = _data_files(serial)
    for name in ("000000", "000001"):
        for file, data in reference.items():
            if file.startswith(f"samples/{name}/") or file in (f"points/{name}.bin", f"markers/{name}.json"):
                assert fs.cat_file(f"{root}/{file}") == data, file
    assert json.loads(fs.cat_file(f"{root}/dataset.json")) == document
    assert {Path(p).name for p in fs.ls(root, detail=False)} >= {"coco_train.json", "rebar_infos_train.pkl"}
    fs.rm(root, recursive=True)


def test_a_sample_that_always_fails_is_recorded_once_with_its_reason_and_exits_1(cluster, tmp_path):
    local_cluster, _ = cluster
    out = tmp_path / "d"
    result = run_cli("dataset", *TINY, "--distance", "40", "--count", "1", "--executor", "dask",
                     "--scheduler", local_cluster.scheduler_address, "--out", str(out))
    assert result.returncode == 1, result.stderr
    assert result.stderr.count("sample 000000 failed: ") == 1
    [sample] = json.loads((out / "dataset.json").read_text())["samples"]
    assert sample["status"] == "failed" and "capture.distance_m: placed only 0 of 4 views" in sample["reason"]
    assert not list((out / "markers").iterdir())  # not complete: a rerun tries it again


def test_cluster_options_are_one_line_errors(tmp_path):
    config = tmp_path / "cluster.toml"
    config.write_text('[sample]\ncores = 2\ngpus = 1\n[workers]\ncores = 1\n')
    for args, field, words in (
            (["--executor", "dask"], "--scheduler", "needs one of --scheduler ADDRESS or --cluster"),
            (["--scheduler", "tcp://x:1"], "--scheduler", "needs --executor dask"),
            (["--executor", "dask", "--cluster", "slurm"], "--cluster-config", "needs --cluster-config FILE"),
            (["--executor", "dask", "--cluster", "local", "--cluster-config", str(config)], "--cluster-config",
             "workers.cores = 1 is less than sample.cores = 2")):
        result = run_cli("dataset", *TINY, "--count", "1", *args, "--out", str(tmp_path / "d"))
        assert result.returncode == 2 and field in result.stderr and words in result.stderr, result.stderr
        assert len(result.stderr.strip().splitlines()) == 1 and not (tmp_path / "d").exists()


def test_a_cluster_that_cannot_start_is_a_one_line_error(tmp_path):
    config = tmp_path / "cluster.toml"
    config.write_text('[ssh]\nhosts = ["nohost.invalid", "nohost.invalid"]\n')
    result = run_cli("dataset", *TINY, "--count", "1", "--executor", "dask", "--cluster", "ssh",
                     "--cluster-config", str(config), "--out", str(tmp_path / "d"))
    assert result.returncode == 2, result.stderr
    assert result.stderr.startswith("error: --cluster: cannot start the ssh cluster (")
    assert len(result.stderr.strip().splitlines()) == 1, result.stderr


def test_a_config_file_makes_gpu_slots_and_cores_dask_resources(tmp_path):
    from rebar_synth.pipeline import cluster_config

    path = tmp_path / "cluster.toml"
    path.write_text('[sample]\ncores = 2\ngpus = 1\nmemory = "3GiB"\n[workers]\ncores = 8\ngpus = 2\n'
                    '[slurm]\nwalltime = "04:00:00"\n')
    config = cluster_config.load(path)
    assert config.sample_resources() == {"cores": 2.0, "GPU": 1.0}
    assert config.worker_resources() == {"cores": 8.0, "GPU": 2.0}
    assert config.slots() == 4 and config.job_memory() == "12GiB" and config.walltime == "04:00:00"
    assert cluster_config.load(None).sample_resources() is None  # no file: workers declare nothing, tasks ask nothing


def test_a_slurm_job_asks_for_the_config_files_resources(tmp_path):
    from rebar_synth.pipeline import cluster_config
    from rebar_synth.pipeline.executors import slurm_cluster

    path = tmp_path / "cluster.toml"
    path.write_text('[sample]\ncores = 2\ngpus = 1\nmemory = "3GiB"\n[workers]\ncores = 8\ngpus = 2\ncount = 3\n'
                    '[slurm]\nwalltime = "04:00:00"\nqueue = "gpu"\ndirectives = ["--gres=gpu:2"]\n')
    with slurm_cluster(cluster_config.load(path)) as cluster:  # dask-jobqueue's own job script, none submitted
        script = cluster.job_script()
    for line in ("#SBATCH -p gpu", "#SBATCH -t 04:00:00", "#SBATCH --cpus-per-task=8", "#SBATCH --gres=gpu:2",
                 "--resources cores=8,GPU=2"):
        assert line in script, script


@pytest.fixture
def ssh_hosts(tmp_path):
    """Two host names, node1 and node2, that reach an SSH server on this machine through the user's
    ~/.ssh (config, known_hosts, a key): what `--cluster ssh` meets on real hosts.  Yields HOME."""
    import asyncssh

    home = tmp_path / "home"
    (home / ".ssh").mkdir(parents=True)
    host_key, client_key = (asyncssh.generate_private_key("ssh-ed25519") for _ in range(2))
    host_key.write_private_key(str(tmp_path / "host_key"))
    client_key.write_private_key(str(home / ".ssh" / "id_ed25519"))
    client_key.write_public_key(str(tmp_path / "authorized_keys"))
    quiet_node = dict(os.environ, DASK_LOGGING__DISTRIBUTED="warning")  # SSHCluster must still find its nodes
    server = subprocess.Popen([sys.executable, "-W", "ignore", str(Path(__file__).parent / "ssh_host.py"),
                               str(tmp_path / "host_key"), str(tmp_path / "authorized_keys")],
                              stdout=subprocess.PIPE, text=True, env=quiet_node)
    try:
        port = int(server.stdout.readline())
        (home / ".ssh" / "known_hosts").write_text(f"[127.0.0.1]:{port} {host_key.export_public_key().decode()}")
        (home / ".ssh" / "config").write_text(f"Host node1 node2\n  HostName 127.0.0.1\n  Port {port}\n")
        yield home
    finally:
        server.kill()
        server.wait()


def test_an_ssh_cluster_of_two_hosts_makes_the_same_dataset(serial, ssh_hosts, tmp_path):
    """`--cluster ssh`: the scheduler on node1 and a worker on node2, both started over SSH."""
    config = tmp_path / "cluster.toml"
    config.write_text(f'[workers]\ncount = 2\npython = "{sys.executable}"\n[ssh]\nhosts = ["node1", "node2"]\n')
    out = tmp_path / "d"
    env = dict(os.environ, HOME=str(ssh_hosts), PYTHONUNBUFFERED="1")
    result = subprocess.run([sys.executable, "-m", "rebar_synth", "dataset", *TINY, "--count", str(COUNT),
                             "--executor", "dask", "--cluster", "ssh", "--cluster-config", str(config),
                             "--out", str(out)], capture_output=True, text=True, timeout=600, env=env)
    assert result.returncode == 0, result.stderr[-3000:]
    assert "workers now, dashboard http" in result.stderr, result.stderr[-2000:]
    assert _data_files(out) == _data_files(serial)


def _worker_threads_cap():
    return os.environ.get("OMP_NUM_THREADS")


def test_a_sample_process_on_a_dask_worker_is_not_held_to_one_thread(cluster):
    """The nanny caps its worker's own threads at one and trims its memory at once; the sample process
    it starts is left as the local pool leaves it."""
    from rebar_synth.pipeline.sample_task import sample_environment

    _, client = cluster
    assert client.submit(_worker_threads_cap, pure=False).result() == "1"
    environment = client.submit(sample_environment, pure=False).result()
    assert "OMP_NUM_THREADS" not in environment and "MALLOC_TRIM_THRESHOLD_" not in environment
