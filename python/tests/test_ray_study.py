"""A small study on a local Ray cluster (a head and two worker nodes on this machine):
two variants x two seeds, one trial's worker killed during its learning run; Ray runs it
again and it resumes from its checkpoint; every trial finishes and the report is written.

Needs the `train` binary with the learners: set PLATOON_TRAIN to it (scripts/test.sh runs
this file, marked `training`, after building it)."""

import os
import signal
import threading
import time
from pathlib import Path

import pytest

ray = pytest.importorskip("ray")
from ray.cluster_utils import Cluster  # noqa: E402

from platoon_join import ray_study  # noqa: E402

pytestmark = pytest.mark.training

STUDY = """
seeds = [1, 2]
decision_steps = 4096
set.envs = 1
set.checkpoint_every = 1024
set.log_every = 1024
set.ppo.rollout = 1024
set.evaluation.every = 0

[evaluation]
loads = "2000,2000"
events_per_load = 2
seed = 11
envs = 1

[[evaluation.condition]]
name = "unshielded"
shield = "off"

[[variant]]
name = "ppo"
algo = "ppo"

[[variant]]
name = "ppo-no-ttc"
algo = "ppo"
set.env.ttc_penalty = false
"""


def _train() -> str:
    path = os.environ.get("PLATOON_TRAIN")
    if not path:
        pytest.skip("PLATOON_TRAIN (the train binary with the learners) is not set")
    assert Path(path).is_file(), f"PLATOON_TRAIN={path} is not a file"
    return path


def test_a_study_on_ray_survives_a_lost_worker(tmp_path):
    train = _train()
    study = tmp_path / "study.toml"
    study.write_text(STUDY)
    out = tmp_path / "study"
    victim = out / "trials" / "ppo" / "seed-1"

    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 0})
    workers = [cluster.add_node(num_cpus=1) for _ in range(2)]
    cluster.wait_for_nodes()
    ray.init(address=cluster.address, log_to_driver=False)
    try:
        assert len([n for n in ray.nodes() if n["Alive"]]) == 3
        result = {}

        def drive():
            try:
                result["ok"] = ray_study.run_study(
                    str(study), str(out), train, cpus_per_trial=1, max_retries=2
                )
            except Exception as e:  # the assertion below shows it
                result["error"] = e

        driver = threading.Thread(target=drive)
        driver.start()
        # Once the victim's run has a checkpoint, kill the Ray worker running it.
        log = out / "ray" / "ppo_seed-1.log"
        deadline = time.time() + 600
        while not (victim / "run" / "checkpoints" / "latest").exists():
            assert time.time() < deadline, "no checkpoint"
            assert driver.is_alive(), result
            time.sleep(0.2)
        assert not (victim / "trained.json").exists()
        worker_pid = int(log.read_text().split("pid ")[1].split()[0])
        os.kill(worker_pid, signal.SIGKILL)
        driver.join(timeout=900)
        assert not driver.is_alive(), "the study did not finish"
        assert "error" not in result, result.get("error")

        ran = result["ok"]["ran"]
        assert sorted(ran) == ["ppo-no-ttc/seed-1", "ppo-no-ttc/seed-2", "ppo/seed-1", "ppo/seed-2"]
        attempts = log.read_text().count("--- attempt")
        assert attempts == 2, log.read_text()
        assert "resumed from the checkpoint" in (victim / "learn.log").read_text()
        assert all(state == "done" for _, state in ray_study.plan(train, str(study), str(out)))
        report = result["ok"]["report"]
        assert report["trials"] == 4 and report["missing"] == 0, report
        assert (out / "report" / "report.md").is_file()
    finally:
        ray.shutdown()
        for w in workers:
            try:
                cluster.remove_node(w)
            except Exception:
                pass
        cluster.shutdown()
