"""Batch localization and the experiment grid on Ray.

Each Ray task runs omniloc's unit of work, the command line as a Slurm array task or a Kubernetes
Indexed Job would run it (``omniloc localize MAP INPUT --out-dir DIR --skip-existing``), so Ray
is one more scheduler, not a second implementation: what a task writes is what the command
writes, and `localize`'s merged report equals ``omniloc report DIR``'s and a single run's.

* The map goes into Ray's object store once; each node writes it to a local cache file the first
  time one of its tasks needs it (by its SHA-256), so it crosses the network once per node.
* Exit status 75 (I/O, disk full) and a task whose worker or node died are retried, up to
  `max_retries`; exit status 65 (a damaged recording, another camera) is not: the input is
  named in the report's ``failed`` list and the others go on.
* `out_dir` must be a folder every node sees (on one machine, any folder; on a cluster, shared
  storage). Every node needs the ``omniloc`` binary (``cargo install --path .``; or `binary=`,
  or ``OMNILOC_BIN``).

From the command line: ``omniloc fleet localize MAP LOGS... --out-dir DIR`` calls `localize`
(and ``omniloc fleet eval ...`` calls `eval`).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import pathlib
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from typing import Any, Dict, List, Optional, Sequence

#: Exit status of the command line for an input not worth retrying (a damaged log, another
#: camera) and for a failure worth retrying (I/O, disk full): the contract of docs/schedulers.md.
BAD_INPUT = 65
RETRYABLE = 75

_SUMMARY = re.compile(r"(\d+) inputs: (\d+) done now, (\d+) done already, (\d+) failed")


class RetryableFailure(Exception):
    """A task's command failed in a way a second try may not (exit 75, or killed): Ray retries
    it."""


def find_binary(binary: Optional[str] = None) -> str:
    """The ``omniloc`` binary: `binary`, else ``OMNILOC_BIN``, else the one on PATH."""
    candidate = binary or os.environ.get("OMNILOC_BIN") or shutil.which("omniloc")
    if not candidate or not os.access(candidate, os.X_OK):
        raise FileNotFoundError(
            "no omniloc binary: install it on every node (cargo install --path .), or give "
            "binary= / OMNILOC_BIN"
        )
    return os.path.abspath(candidate)


def _die_with_parent() -> None:
    # A task's command ends with its worker: a killed worker leaves no orphan writing outputs.
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except OSError:
        pass


def _node_map(map_ref: List[Any], sha256: str) -> str:
    """This node's copy of the map: fetched from the object store the first time a task here
    needs it, then read from the node's cache folder."""
    import ray

    folder = pathlib.Path(os.environ.get("OMNILOC_MAP_CACHE", tempfile.gettempdir())) / "omniloc-maps"
    path = folder / f"{sha256}.omap"
    if not path.exists():
        folder.mkdir(parents=True, exist_ok=True)
        data = ray.get(map_ref[0])
        partial = folder / f".{sha256}.{os.getpid()}.partial"
        partial.write_bytes(data)
        os.replace(partial, path)
    return str(path)


def _run(command: List[str], threads: int = 0) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    if threads:
        # As many threads as the task holds CPUs: tasks side by side do not oversubscribe.
        env["RAYON_NUM_THREADS"] = str(threads)
    return subprocess.run(command, capture_output=True, text=True, env=env, preexec_fn=_die_with_parent)


def _outcome(proc: subprocess.CompletedProcess, what: str) -> Dict[str, Any]:
    if proc.returncode not in (0, BAD_INPUT):
        why = f"killed by signal {-proc.returncode}" if proc.returncode < 0 else f"exit {proc.returncode}"
        raise RetryableFailure(f"{what}: {why}: {proc.stderr.strip()[-2000:]}")
    m = _SUMMARY.search(proc.stdout)
    counts = [int(g) for g in m.groups()] if m else [0, 0, 0, 0]
    return {
        "status": proc.returncode,
        "inputs": counts[0],
        "done_now": counts[1],
        "done_already": counts[2],
        "failed": counts[3],
        "stderr": proc.stderr.strip()[-2000:] if proc.returncode else "",
    }


def _localize_task(
    binary: str, map_ref: List[Any], sha256: str, inputs: List[str], out_dir: str, flags: List[str], threads: int
):
    map_path = _node_map(map_ref, sha256)
    command = [binary, "localize", map_path, *inputs, "--out-dir", out_dir, "--skip-existing", *flags]
    return _outcome(_run(command, threads), " ".join(inputs))


def _command_task(command: List[str], what: str, threads: int):
    return _outcome(_run(command, threads), what)


def _connect(address: Optional[str], num_cpus: Optional[int]) -> None:
    import ray

    if not ray.is_initialized():
        ray.init(address=address, num_cpus=num_cpus, include_dashboard=False, log_to_driver=False)


class _Bar:
    """A progress bar over recordings on stderr, and the summary line."""

    def __init__(self, what: str, total: int, show: bool) -> None:
        self.what, self.total, self.show = what, total, show
        self.start = time.perf_counter()
        self.done = 0
        self.failed = 0

    def step(self, outcome: Dict[str, Any], units: int) -> None:
        self.done += units
        self.failed += outcome.get("failed", 0)
        if self.show:
            width = 30
            filled = int(width * self.done / max(self.total, 1))
            sys.stderr.write(
                f"\r{self.what} [{'#' * filled}{'.' * (width - filled)}] {self.done}/{self.total}"
                f"{f', {self.failed} failed' if self.failed else ''} {time.perf_counter() - self.start:.1f} s"
            )
            sys.stderr.flush()

    def close(self) -> float:
        seconds = time.perf_counter() - self.start
        if self.show:
            sys.stderr.write("\n")
        return seconds


def localize(
    map_path: os.PathLike | str,
    logs: Sequence[os.PathLike | str],
    out_dir: os.PathLike | str,
    *,
    shards: Optional[int] = None,
    method: str = "hierarchical",
    track: Optional[str] = None,
    seed: int = 1,
    extra_flags: Sequence[str] = (),
    max_retries: int = 3,
    threads_per_task: int = 1,
    binary: Optional[str] = None,
    address: Optional[str] = None,
    num_cpus: Optional[int] = None,
    progress: bool = True,
) -> Dict[str, Any]:
    """Localizes every recording in `logs` against the map as Ray tasks, one per recording (or
    `shards` tasks, each every N-th recording), writing ``out_dir/<name>.estimates.mcap`` as
    ``omniloc localize --out-dir`` does; outputs already there that verify are passed over.

    `method`, `track` (``causal``/``smoothed``), `seed` and `extra_flags` are ``omniloc
    localize``'s. Connects to Ray at `address` (or starts it locally with `num_cpus`) unless it
    is already initialised. Each task holds `threads_per_task` CPUs and runs that many threads.
    Returns the merged report (`omniloc.report` of `out_dir`: pooled,
    per recording, failed inputs under ``failed``) with what the run did under ``fleet``.
    """
    import ray

    import omniloc

    _connect(address, num_cpus)
    exe = find_binary(binary)
    logs = [os.fspath(p) for p in logs]
    out = os.path.abspath(os.fspath(out_dir))
    os.makedirs(out, exist_ok=True)
    data = pathlib.Path(map_path).read_bytes()
    sha256 = hashlib.sha256(data).hexdigest()
    map_ref = ray.put(data)
    flags = ["--method", method, "--seed", str(seed), *extra_flags]
    if track:
        flags += ["--track", track]
    groups = [logs[i::shards] for i in range(shards)] if shards else [[p] for p in logs]
    groups = [g for g in groups if g]
    task = ray.remote(num_cpus=threads_per_task, max_retries=max_retries, retry_exceptions=[RetryableFailure])(
        _localize_task
    )
    pending = {task.remote(exe, [map_ref], sha256, g, out, flags, threads_per_task): len(g) for g in groups}
    bar = _Bar("localize", len(logs), progress)
    outcomes = []
    while pending:
        ready, _ = ray.wait(list(pending), num_returns=1)
        for ref in ready:
            outcome = ray.get(ref)
            outcomes.append(outcome)
            bar.step(outcome, pending.pop(ref))
    seconds = bar.close()
    report = omniloc.report(out)
    summary = {
        "recordings": len(logs),
        "tasks": len(groups),
        "done_now": sum(o["done_now"] for o in outcomes),
        "done_already": sum(o["done_already"] for o in outcomes),
        "failed": sum(o["failed"] for o in outcomes),
        "seconds": seconds,
        "workers": int(ray.cluster_resources().get("CPU", 0)),
    }
    report["fleet"] = summary
    if progress:
        print(
            f"fleet localize: {summary['recordings']} recordings in {summary['tasks']} tasks on "
            f"{summary['workers']} CPUs: {summary['done_now']} done now, {summary['done_already']} "
            f"done already, {summary['failed']} failed, {seconds:.1f} s -> {out}",
            file=sys.stderr,
        )
    return report


def eval(  # noqa: A001 - the command's name
    train: Sequence[os.PathLike | str],
    test: Sequence[os.PathLike | str],
    out_dir: os.PathLike | str,
    *,
    flags: Sequence[str] = (),
    max_retries: int = 3,
    binary: Optional[str] = None,
    address: Optional[str] = None,
    num_cpus: Optional[int] = None,
    progress: bool = True,
) -> Dict[str, Any]:
    """Runs ``omniloc eval`` (the method's experiment grid) as Ray tasks: first one task per
    descriptor computes the descriptor logs of every training and test image into
    ``out_dir/cache`` (each image described once per descriptor), then one task per
    configuration (``--shard I/C``) builds and scores its map from them, then the driver
    collects the results and writes the tables, as one ``omniloc eval`` would. `flags` are
    ``omniloc eval``'s (``--descriptors``, ``--rough``, ``--zones``, ...). Returns the
    configurations' results (``runs``) and the tables' folder."""
    import ray

    _connect(address, num_cpus)
    exe = find_binary(binary)
    out = os.path.abspath(os.fspath(out_dir))
    base = [exe, "eval", "--train", *map(os.fspath, train), "--test", *map(os.fspath, test), "-o", out, *flags]
    plan = subprocess.run([*base, "--plan"], capture_output=True, text=True)
    if plan.returncode != 0:
        raise ValueError(f"omniloc eval --plan: {plan.stderr.strip()}")
    size = json.loads(plan.stdout.strip().splitlines()[-1])
    task = ray.remote(num_cpus=1, max_retries=max_retries, retry_exceptions=[RetryableFailure])(_command_task)
    start = time.perf_counter()
    d, c = size["descriptors"], size["configurations"]

    def stage(commands: List[List[str]], what: str) -> None:
        pending = [task.remote(cmd, f"{what} {i}", 1) for i, cmd in enumerate(commands)]
        bar = _Bar(f"eval {what}", len(commands), progress)
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            for ref in ready:
                outcome = ray.get(ref)
                if outcome["status"] != 0:
                    raise ValueError(f"omniloc eval {what}: {outcome['stderr']}")
                bar.step(outcome, 1)
        bar.close()

    stage([[*base, "--describe-only", "--shard", f"{i}/{d}"] for i in range(d)], "descriptors")
    stage([[*base, "--shard", f"{i}/{c}"] for i in range(c)], "configurations")
    collect = subprocess.run(base, capture_output=True, text=True)
    if collect.returncode != 0:
        raise ValueError(f"omniloc eval (collecting): {collect.stderr.strip()}")
    runs = [json.loads(p.read_text()) for p in sorted(pathlib.Path(out, "runs").glob("*.json")) if p.name != "compass.json"]
    seconds = time.perf_counter() - start
    if progress:
        print(f"fleet eval: {d} descriptors, {c} configurations in {seconds:.1f} s -> {out}", file=sys.stderr)
    return {"runs": runs, "folder": out, "summary": collect.stdout, "seconds": seconds}


def _render(binary: str, folder: pathlib.Path, name: str, frames: int, seed: int) -> str:
    """One tour of the twin as an image log (the same camera as the sample logs)."""
    render = folder / f"render-{name}"
    log = folder / f"{name}.mcap"
    for command in (
        [binary, "simulate", "--lab", "builtin", "--condition", ["cloudy", "night", "sunny"][seed % 3], "--seed",
         str(100 + seed), "--path-seed", str(50 + seed), "--frames", str(frames), "--size", "320x240", "--quality",
         "80", "-o", str(render)],
        [binary, "ingest", str(render), "-o", str(log)],
    ):
        subprocess.run(command, check=True, capture_output=True)
    shutil.rmtree(render)
    return str(log)


def bench(
    train: os.PathLike | str,
    *,
    recordings: int = 12,
    frames: int = 40,
    workers: Sequence[int] = (1, 2),
    binary: Optional[str] = None,
) -> Dict[str, Any]:
    """Throughput of batch localization: the serial command over `recordings` rendered tours of
    `frames` images, beside Ray with each number of `workers` (one CPU and thread a task), in one
    run; and the overhead of a Ray task, from one-image recordings. Prints the table; returns
    the figures."""
    import ray

    exe = find_binary(binary)
    work = pathlib.Path(tempfile.mkdtemp(prefix="omniloc-fleet-bench-"))
    try:
        sys.stderr.write(f"rendering {recordings} tours of {frames} images and a map ...\n")
        logs = [_render(exe, work, f"tour{i:03}", frames, i) for i in range(recordings)]
        tiny = [_render(exe, work, f"one{i:03}", 1, 1000 + i) for i in range(8)]
        map_path = work / "map.omap"
        subprocess.run([exe, "map", "build", os.fspath(train), "-o", str(map_path)], check=True, capture_output=True)
        manifest = work / "inputs.txt"
        manifest.write_text("\n".join(logs) + "\n")
        images = recordings * frames
        rows = []
        t = time.perf_counter()
        subprocess.run([exe, "localize", str(map_path), "--manifest", str(manifest), "-o", str(work / "serial.mcap")],
                       check=True, capture_output=True)
        serial = time.perf_counter() - t
        rows.append(("serial command (all cores)", os.cpu_count() or 0, serial, images / serial))
        one_s = []
        for p in tiny:
            t = time.perf_counter()
            subprocess.run([exe, "localize", str(map_path), p, "-o", str(work / "one.mcap")], check=True,
                           capture_output=True, env={**os.environ, "RAYON_NUM_THREADS": "1"})
            one_s.append(time.perf_counter() - t)
        overhead = None
        for w in workers:
            if ray.is_initialized():
                ray.shutdown()
            ray.init(num_cpus=w, include_dashboard=False, log_to_driver=False)
            # Warm: the workers start and the map reaches the node before the clock runs.
            localize(map_path, tiny[:w], work / f"warm{w}", binary=exe, progress=False)
            t = time.perf_counter()
            localize(map_path, logs, work / f"ray{w}", binary=exe, progress=False)
            seconds = time.perf_counter() - t
            rows.append((f"Ray, {w} worker{'s' if w > 1 else ''}", w, seconds, images / seconds))
            if w == 1:
                t = time.perf_counter()
                localize(map_path, tiny, work / "tiny", binary=exe, progress=False)
                per_task = (time.perf_counter() - t) / len(tiny)
                overhead = per_task - sum(one_s) / len(one_s)
            ray.shutdown()
        print(f"batch localization, {recordings} recordings x {frames} images ({images}), map of the sample training tour")
        print(f"{'run':<30} {'CPUs':>5} {'seconds':>9} {'images/s':>9} {'vs serial':>10}")
        for name, cpus, seconds, rate in rows:
            print(f"{name:<30} {cpus:>5} {seconds:>9.2f} {rate:>9.1f} {rate / rows[0][3]:>9.2f}x")
        command_s = sum(one_s) / len(one_s)
        print(f"one-image recording: the command alone {command_s * 1000:.0f} ms (process start, map load, one image); "
              f"as a Ray task {(command_s + (overhead or 0)) * 1000:.0f} ms: Ray's overhead {(overhead or 0) * 1000:.0f} ms a task")
        return {
            "images": images,
            "rows": [dict(zip(("run", "cpus", "seconds", "images_per_s"), r)) for r in rows],
            "command_s": command_s,
            "ray_overhead_s": overhead,
        }
    finally:
        shutil.rmtree(work, ignore_errors=True)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """``python -m omniloc.fleet localize|eval ...``, which ``omniloc fleet`` runs."""
    parser = argparse.ArgumentParser(prog="omniloc fleet", description="omniloc's batch work as Ray tasks")
    sub = parser.add_subparsers(dest="command", required=True)
    loc = sub.add_parser("localize", help="localize recordings, one Ray task per recording (or shard)")
    loc.add_argument("map")
    loc.add_argument("logs", nargs="*")
    loc.add_argument("--manifest", help="more inputs, one path per line")
    loc.add_argument("--out-dir", required=True)
    loc.add_argument("--shards", type=int)
    loc.add_argument("--method", default="hierarchical")
    loc.add_argument("--track", choices=["causal", "smoothed"])
    loc.add_argument("--seed", type=int, default=1)
    loc.add_argument("--json", help="also write the merged report here")
    ev = sub.add_parser("eval", help="the experiment grid, one Ray task per configuration")
    ev.add_argument("--train", nargs="+", required=True)
    ev.add_argument("--test", nargs="+", required=True)
    ev.add_argument("-o", "--output", required=True)
    be = sub.add_parser("bench", help="throughput against Ray workers, beside the serial command")
    be.add_argument("--train", required=True, help="the training log of the map")
    be.add_argument("--recordings", type=int, default=12)
    be.add_argument("--frames", type=int, default=40)
    be.add_argument("--ray-workers", default="1,2", help="comma-separated worker counts")
    for p in (loc, ev):
        p.add_argument("--address", help="a running Ray cluster (default: start one here)")
        p.add_argument("--workers", type=int, help="CPUs of the local Ray started here")
        p.add_argument("--max-retries", type=int, default=3)
    args, rest = parser.parse_known_args(argv)
    if args.command == "bench":
        bench(args.train, recordings=args.recordings, frames=args.frames,
              workers=[int(w) for w in args.ray_workers.split(",")])
        return 0
    if args.command == "localize":
        logs = list(args.logs)
        if args.manifest:
            root = pathlib.Path(args.manifest).parent
            for line in pathlib.Path(args.manifest).read_text().splitlines():
                line = line.strip()
                if line and not line.startswith("#"):
                    logs.append(str(root / line) if not os.path.isabs(line) else line)
        if not logs:
            parser.error("no recordings: give LOGS or --manifest")
        report = localize(
            args.map, logs, args.out_dir, shards=args.shards, method=args.method, track=args.track,
            seed=args.seed, extra_flags=rest, max_retries=args.max_retries, address=args.address,
            num_cpus=args.workers,
        )
        if args.json:
            pathlib.Path(args.json).write_text(json.dumps(report, indent=2))
        print(json.dumps({k: report[k] for k in ("hit_ratio", "mean_error_cm", "images") if k in report}))
        for f in report.get("failed", []):
            print(f"failed: {f['input']} ({f['failure']}): {f['error']}", file=sys.stderr)
        return BAD_INPUT if report.get("failed") else 0
    result = eval(
        args.train, args.test, args.output, flags=rest, max_retries=args.max_retries,
        address=args.address, num_cpus=args.workers,
    )
    print(result["summary"], end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
