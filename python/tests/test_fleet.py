"""omniloc.fleet on a real local Ray cluster: the unit of work as Ray tasks, its faults, and its
merged report against one run and a sharded run of the command line.

Ray is started on loopback only: these tests skip (fail under OMNILOC_REQUIRE_TOOLS=1) where
Ray would bind another address; .ci/run runs them in a network namespace that has only lo."""

import json
import os
import stat
import threading
import time

import pytest

from conftest import REQUIRED, SAMPLES, binary, cli, need

omniloc = need("omniloc")
ray = need("ray")
fleet = pytest.importorskip("omniloc.fleet")

RECORDINGS = 12


def loopback_only():
    from ray._private import services

    address = services.get_node_ip_address()
    if not address.startswith("127."):
        message = (
            f"Ray would bind {address}: its tests run on loopback only, in a network namespace with "
            "only lo (as .ci/run does: ip netns add omniloc-ci; ip netns exec omniloc-ci ...)"
        )
        if REQUIRED:
            pytest.fail(message)
        pytest.skip(message)


def without_timings(v):
    if isinstance(v, dict):
        return {k: without_timings(x) for k, x in v.items() if k not in ("ms_per_image", "fleet")}
    if isinstance(v, list):
        return [without_timings(x) for x in v]
    return v


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    """Twelve short tours of the twin, each with its own seeds and light, and the map."""
    d = tmp_path_factory.mktemp("fleet")
    logs = []
    for i in range(RECORDINGS):
        folder = d / f"render{i}"
        condition = ["cloudy", "night", "sunny"][i % 3]
        cli("simulate", "--lab", "builtin", "--condition", condition, "--seed", 20 + i, "--path-seed", 10 + i,
            "--frames", 6, "--size", "320x240", "--quality", 80, "-o", folder)
        log = d / f"tour{i:02}.mcap"
        cli("ingest", folder, "-o", log)
        logs.append(str(log))
    map_path = d / "map.omap"
    cli("map", "build", SAMPLES / "train-cloudy.mcap", "-o", map_path)
    manifest = d / "inputs.txt"
    manifest.write_text("\n".join(logs) + "\n")
    one = d / "one.mcap"
    cli("localize", map_path, "--manifest", manifest, "-o", one)
    single = json.loads(cli("report", one, "--json").stdout)
    return {"dir": d, "logs": logs, "map": map_path, "manifest": manifest, "single": single}


@pytest.fixture(scope="module")
def local_ray():
    loopback_only()
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def wrapper(tmp_path, body=""):
    """An `omniloc` that logs each call to calls.txt, runs `body` (shell) first, then the real
    binary: what a test needs to see and to break a task from outside."""
    calls = tmp_path / "calls.txt"
    script = tmp_path / "omniloc-wrapped"
    script.write_text(f'#!/bin/sh\necho "$*" >> "{calls}"\n{body}\nexec "{binary()}" "$@"\n')
    script.chmod(script.stat().st_mode | stat.S_IEXEC)
    return str(script), calls


def calls_for(calls, name):
    return sum(1 for line in calls.read_text().splitlines() if name in line)


def test_a_ray_run_a_sharded_run_and_one_run_give_one_report(recordings, local_ray, tmp_path):
    r = recordings
    # The command line in three shards, as a Slurm array would run it.
    sharded = tmp_path / "sharded"
    for i in range(3):
        cli("localize", r["map"], "--manifest", r["manifest"], "--shard", f"{i}/3", "--out-dir", sharded,
            env={**os.environ, "SLURM_ARRAY_TASK_ID": str(i)})
    from_shards = json.loads(cli("report", sharded, "--json").stdout)
    # Ray: one task per recording, then one per shard of four.
    per_recording = fleet.localize(r["map"], r["logs"], tmp_path / "ray", binary=str(binary()), progress=False)
    per_shard = fleet.localize(r["map"], r["logs"], tmp_path / "ray4", shards=4, binary=str(binary()), progress=False)
    assert per_recording["fleet"]["done_now"] == RECORDINGS and per_recording["fleet"]["tasks"] == RECORDINGS
    assert per_shard["fleet"]["tasks"] == 4
    single = without_timings(r["single"])
    assert single["images"] == RECORDINGS * 6 and len(single["logs"]) == RECORDINGS
    assert without_timings(from_shards) == single
    assert without_timings(per_recording) == single
    assert without_timings(per_shard) == single
    # A second run passes over every verified output: no work, the same report.
    again = fleet.localize(r["map"], r["logs"], tmp_path / "ray", binary=str(binary()), progress=False)
    assert again["fleet"]["done_now"] == 0 and again["fleet"]["done_already"] == RECORDINGS
    assert without_timings(again) == single


def test_a_damaged_recording_fails_once_and_is_named_while_the_others_complete(recordings, local_ray, tmp_path):
    r = recordings
    damaged = tmp_path / "damaged.mcap"
    data = open(r["logs"][3], "rb").read()
    damaged.write_bytes(data[: len(data) // 2])
    logs = [*r["logs"][:3], str(damaged), *r["logs"][4:]]
    exe, calls = wrapper(tmp_path)
    report = fleet.localize(r["map"], logs, tmp_path / "out", binary=exe, max_retries=3, progress=False)
    assert calls_for(calls, "damaged.mcap") == 1, calls.read_text()
    assert [f["input"] for f in report["failed"]] == [str(damaged)]
    assert report["failed"][0]["failure"] == "bad-input"
    assert report["fleet"]["failed"] == 1 and report["fleet"]["done_now"] == RECORDINGS - 1
    assert len(report["logs"]) == RECORDINGS - 1


def test_a_worker_killed_mid_task_is_retried_and_the_results_are_unchanged(recordings, local_ray, tmp_path):
    r = recordings
    marker = tmp_path / "killed-once"
    # The first call for tour05 kills the Ray worker running it (the wrapper's parent).
    exe, calls = wrapper(tmp_path, f'case "$*" in *tour05*) if [ ! -e "{marker}" ]; then touch "{marker}"; kill -9 $PPID; sleep 5; fi;; esac')
    report = fleet.localize(r["map"], r["logs"], tmp_path / "out", binary=exe, max_retries=2, progress=False)
    assert marker.exists()
    assert calls_for(calls, "tour05") == 2, calls.read_text()
    assert without_timings(report) == without_timings(r["single"])


def test_a_failure_worth_retrying_is_retried_until_it_passes(recordings, local_ray, tmp_path):
    r = recordings
    counter = tmp_path / "tries"
    # Exit 75 (what the command gives for I/O errors) twice, then the real run.
    exe, calls = wrapper(tmp_path, f'case "$*" in *tour07*) echo x >> "{counter}"; [ $(wc -l < "{counter}") -le 2 ] && exit 75;; esac')
    report = fleet.localize(r["map"], r["logs"][6:9], tmp_path / "out", binary=exe, max_retries=3, progress=False)
    assert calls_for(calls, "tour07") == 3
    assert "failed" not in report and len(report["logs"]) == 3
    # With fewer retries than failures the error comes back to the caller.
    counter.unlink()
    with pytest.raises(Exception, match="exit 75"):
        fleet.localize(r["map"], r["logs"][7:8], tmp_path / "out2", binary=exe, max_retries=1, progress=False)


def test_the_grid_on_ray_equals_one_eval_and_describes_each_image_once(local_ray, tmp_path):
    flags = ["--descriptors", "hog", "--rough", "nearest,lda", "--fine", "retrieval", "--zones", "rooms,spectral:3",
             "--compass-frames", "0"]
    train, test = [SAMPLES / "train-cloudy.mcap"], [SAMPLES / "test-night.mcap", SAMPLES / "test-sunny.mcap"]
    one = tmp_path / "one"
    cli("eval", "--train", *train, "--test", *test, "-o", one, *flags)
    result = fleet.eval(train, test, tmp_path / "ray", flags=flags, binary=str(binary()), progress=False)
    assert len(result["runs"]) == 4

    def scores(folder):
        out = {}
        for p in sorted((folder / "runs").glob("*.json")):
            run = json.loads(p.read_text())
            run.pop("build_seconds")
            for t in run["tests"]:
                t.pop("rough_ms"), t.pop("fine_ms")
            out[p.name] = run
        return out

    assert scores(tmp_path / "ray") == scores(one)
    assert (tmp_path / "ray" / "summary.md").read_text() .count("|") > 10
    # Descriptors first, once per image: no configuration task wrote the cache again.
    cache = [p.stat().st_mtime for p in (tmp_path / "ray" / "cache").glob("*.mcap")]
    runs = [p.stat().st_mtime for p in (tmp_path / "ray" / "runs").glob("*.json")]
    assert len(cache) == 3 and max(cache) <= min(runs)


def test_a_node_removed_mid_run_leaves_the_results_unchanged(recordings, tmp_path):
    loopback_only()
    from ray.cluster_utils import Cluster

    if ray.is_initialized():
        ray.shutdown()
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 0, "include_dashboard": False})
    nodes = [cluster.add_node(num_cpus=1) for _ in range(2)]
    cluster.wait_for_nodes()
    try:
        ray.init(address=cluster.address, log_to_driver=False)
        r = recordings
        # Each call takes a second, so the run is under way when a node goes.
        exe, calls = wrapper(tmp_path, "sleep 1")
        timer = threading.Timer(2.5, cluster.remove_node, args=[nodes[1]])
        timer.start()
        start = time.perf_counter()
        report = fleet.localize(r["map"], r["logs"], tmp_path / "out", binary=exe, max_retries=3, progress=False)
        timer.join()
        assert time.perf_counter() - start > 2.5
        assert len(ray.nodes()) == 3 and sum(n["Alive"] for n in ray.nodes()) == 2
        assert without_timings(report) == without_timings(r["single"])
    finally:
        ray.shutdown()
        cluster.shutdown()
