"""The Ray RLlib example runs: env runners with their own SUMO sample and PPO trains."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("ray.rllib")

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "rllib_ppo.py"


def test_the_rllib_example_samples_and_trains():
    env = dict(os.environ)
    env.pop("RAY_ADDRESS", None)  # a local cluster, whatever the caller's shell says
    out = subprocess.run(
        [sys.executable, str(EXAMPLE), "--runners", "1", "--iterations", "2", "--batch", "100"],
        capture_output=True, text=True, timeout=600, env=env,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    report = json.loads(out.stdout.strip().splitlines()[-1])
    assert report["runners"] == 1
    assert [r["env_steps"] for r in report["iterations"]] == [100, 200]
    assert report["env_steps_per_s"] > 0
