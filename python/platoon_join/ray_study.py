"""A study (``train study``, docs/CLI.md) on a Ray cluster: every unfinished trial one Ray
task, the task one ``train study FILE --out DIR --trial VARIANT/seed-S`` process, Ray
placing the tasks on the cluster's nodes; when all are done, the report.

The contract is ``train study``'s: a trial found finished (in the study folder or the
study's results folder) is not run again, a trial with a checkpoint resumes from it. So a
task whose node or worker is lost is simply run again by Ray (``max_retries``), on any
node, and continues from its last checkpoint; a trial whose process fails is retried the
same way (``retry_exceptions``). ``--with-parent`` makes the trial's process stop (and
checkpoint) when the Ray worker that started it dies, so a lost worker leaves nothing
running behind it; a retry that starts while that process is still checkpointing waits
for the trial folder's lock it holds, so one trial never runs twice at once.

Every node must see the same study folder (this machine, or a shared file system such as
NFS mounted at the same path) and have the ``train`` binary built with the ``training``
feature at the given path.

    python -m platoon_join.ray_study studies/paper.toml --out runs/study-paper \\
        --train target/training/release/train --address auto

With no ``--address`` a local Ray instance is started on this machine.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Optional


def _train_json(train: str, args: list[str], cwd: Optional[str] = None) -> dict:
    """Runs ``train --json ARGS`` and returns its last line of JSON (raises on failure)."""
    out = subprocess.run(
        [train, *args, "--json"], capture_output=True, text=True, cwd=cwd, check=False
    )
    lines = [line for line in out.stdout.splitlines() if line.startswith("{")]
    if out.returncode != 0 or not lines:
        raise RuntimeError(
            f"`{train} {' '.join(args)}` failed ({out.returncode}): {out.stderr[-2000:]}"
        )
    return json.loads(lines[-1])


def plan(train: str, study: str, out: str) -> list[tuple[str, object]]:
    """The study's trials and their states, as ``train study --plan`` reports them."""
    progress = _train_json(train, ["study", study, "--out", out, "--plan"])
    return [(name, state) for name, state in progress["trials"]]


def run_trial(train: str, study: str, out: str, trial: str) -> str:
    """Runs one trial to its end (learning, then its evaluations); returns its name."""
    log = Path(out) / "ray" / (trial.replace("/", "_") + ".log")
    log.parent.mkdir(parents=True, exist_ok=True)
    with open(log, "a", encoding="utf-8") as sink:
        sink.write(f"--- attempt on {os.uname().nodename}, pid {os.getpid()}\n")
        sink.flush()
        code = subprocess.call(
            [train, "study", study, "--out", out, "--trial", trial, "--with-parent"],
            stdout=sink,
            stderr=subprocess.STDOUT,
        )
    if code != 0:
        raise RuntimeError(f"trial {trial} ended with exit status {code}; see {log}")
    return trial


def run_study(
    study: str,
    out: str,
    train: str,
    address: Optional[str] = None,
    cpus_per_trial: float = 2.0,
    max_retries: int = 3,
) -> dict:
    """Runs every unfinished trial of ``study`` as a Ray task, then writes the report.

    Returns ``{"ran": [...], "report": {...}}``: the trials run here and what
    ``train study --report`` wrote.
    """
    import ray

    study, out, train = (str(Path(p).resolve()) for p in (study, out, train))
    Path(out).mkdir(parents=True, exist_ok=True)
    if not ray.is_initialized():
        ray.init(address=address, log_to_driver=False)
    task = ray.remote(run_trial).options(
        num_cpus=cpus_per_trial, max_retries=max_retries, retry_exceptions=True
    )
    pending = [name for name, state in plan(train, study, out) if state != "done"]
    results = ray.get([task.remote(train, study, out, name) for name in pending])
    report = _train_json(train, ["study", study, "--out", out, "--report"])
    return {"ran": results, "report": report}


def main(argv: Optional[list[str]] = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m platoon_join.ray_study",
        description="Runs a `train study` file on a Ray cluster, one task per trial.",
    )
    parser.add_argument("study", help="the study file (TOML), e.g. studies/paper.toml")
    parser.add_argument("--out", required=True, help="the study folder, seen by every node")
    parser.add_argument(
        "--train",
        default="target/training/release/train",
        help="the train binary built with the `training` feature, at this path on every node",
    )
    parser.add_argument(
        "--address", default=None, help="the Ray cluster (`auto`, `ray://HOST:10001`); none: a local one"
    )
    parser.add_argument(
        "--cpus-per-trial",
        type=float,
        default=2.0,
        help="CPUs Ray reserves per trial (its environments; default 2)",
    )
    parser.add_argument(
        "--max-retries", type=int, default=3, help="runs of a lost or failed trial (default 3)"
    )
    args = parser.parse_args(argv)
    result = run_study(
        args.study, args.out, args.train, args.address, args.cpus_per_trial, args.max_retries
    )
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
