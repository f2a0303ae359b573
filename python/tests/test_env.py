"""The platoon_join package against the real SUMO (the venv's, scripts/setup-sumo.sh)."""

import os
import signal
import time

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import platoon_join
from platoon_join import PlatoonJoinEnv, PlatoonJoinError, PlatoonJoinVectorEnv


def test_check_env_passes():
    env = PlatoonJoinEnv(loads=(2000, 2000), episode_decision_steps=200)
    try:
        check_env(env, skip_render_check=True)
    finally:
        env.close()


def test_spaces_are_the_documented_ones():
    env = PlatoonJoinEnv()
    assert env.action_space == gym.spaces.Discrete(6)
    space = env.observation_space
    assert space.shape == (15,) and space.dtype == np.float32
    names = platoon_join.env.observation_names()
    assert names[0] == "v_e" and names[11] == "d_target" and names[14] == "l_p"
    bounds = dict(zip(names, zip(space.low, space.high)))
    assert bounds["d_pm"] == (0.0, 200.0)
    assert bounds["d_target"] == (-200.0, 200.0)
    assert bounds["v_e"] == (0.0, np.inf)
    assert bounds["l_e"] == (0.0, 1.0)
    env.close()


def run_event(env, actions):
    """Steps until the event ends; the steps' (observation, reward, info)."""
    steps = []
    for a in actions:
        obs, reward, terminated, truncated, info = env.step(a)
        assert env.observation_space.contains(obs)
        steps.append((obs, reward, info))
        if terminated or truncated:
            return steps, terminated, truncated
    raise AssertionError("the event did not end")


def test_an_event_is_an_episode_and_sumo_runs_on():
    env = PlatoonJoinEnv(loads=(2000, 2000))
    try:
        obs, info = env.reset(seed=3)
        assert env.observation_space.contains(obs) and info == {}
        # Change lane at once: the event ends at the first step.
        steps, terminated, truncated = run_event(env, [0] * 100)
        assert terminated and not truncated
        obs_end, reward, info = steps[-1]
        assert info["outcome"] in {"success", "failure", "collision"}
        assert info["requested"] == 0 and info["applied"] == 0
        assert reward == pytest.approx(sum(info["reward_terms"].values()), abs=1e-3)
        if info["outcome"] == "success":
            assert info["join_distance"] > 0
            assert info["landed"] and info["landing_speed"] > 0 and info["maneuver_s"] > 2
        assert info["near_collisions"] is not None and info["near_collisions"] >= 0
        # The one decision was let through as asked: nothing substituted.
        assert info["shield_substitutions"] == 0 and info["lane_changes_refused"] == 0
        first_event = info["event"]
        sim_time = info["sim_time"]
        # reset() after the event: the next joiner, without a new SUMO.
        started = time.monotonic()
        obs_next, _ = env.reset()
        assert time.monotonic() - started < 0.05
        np.testing.assert_array_equal(obs_next, obs_end)
        _, _, _, _, info = env.step(3)
        assert info["event"] == first_event + 1 and info["sim_time"] > sim_time
        counts = env.counts()
        assert counts["started"] == first_event + 2
        assert counts["success"] + counts["failure"] + counts["collision"] == first_event + 1
    finally:
        env.close()


def test_the_same_seed_gives_the_same_trajectory():
    def trajectory(seed):
        env = PlatoonJoinEnv(loads=(1000, 1500))
        obs, _ = env.reset(seed=seed)
        out = [obs]
        for a in [3, 1, 5, 3, 2, 4, 3, 3]:
            obs, reward, terminated, truncated, _ = env.step(a)
            out.append(np.append(obs, reward))
            if terminated or truncated:
                env.reset()
        env.close()
        return np.concatenate(out)

    a = trajectory(11)
    np.testing.assert_array_equal(a, trajectory(11))
    assert not np.array_equal(a, trajectory(12))


def test_the_shield_shows_in_info():
    # A setting only the keywords reach (the Rust default is -50) takes effect.
    env = PlatoonJoinEnv(loads=(2000, 2000), shield="veto", abandonment_reward=-7.5)
    try:
        env.reset(seed=5)
        seen = []
        for _ in range(300):
            _, _, terminated, truncated, info = env.step(0)
            seen.append(info)
            if info["shield_refused"]:
                break
            if terminated or truncated:
                env.reset()
        refused = [i for i in seen if i["shield_refused"]]
        assert refused, "the veto shield never refused an immediate lane change"
        assert refused[-1]["outcome"] == "abandoned" and refused[-1]["applied"] is None
        assert refused[-1]["reward_terms"]["abandonment"] == pytest.approx(-7.5)
        assert "TTC" in refused[-1]["shield_verdict"] or "gap" in refused[-1]["shield_verdict"]
    finally:
        env.close()


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match="shield"):
        PlatoonJoinEnv(shield="on")
    with pytest.raises(ValueError, match="loads"):
        PlatoonJoinEnv(loads=(0, 2000))
    with pytest.raises(ValueError, match="episode_decision_steps"):
        PlatoonJoinEnv(episode_decision_steps=0)
    for coarse in (0, 51):
        with pytest.raises(ValueError, match=r"coarse_steps: .* is not in 1..=50"):
            PlatoonJoinEnv(coarse_steps=coarse)
    with pytest.raises(ValueError, match=r"coarse_steps: invalid value: integer `-1`"):
        PlatoonJoinEnv(coarse_steps=-1)
    with pytest.raises(ValueError, match=r"shield_braking.*\"late\""):
        PlatoonJoinEnv(shield_braking="late")
    with pytest.raises(ValueError, match=r"release_guard_s.*must be >= 0"):
        PlatoonJoinEnv(release_guard_s=-1.0)
    with pytest.raises(ValueError, match=r"mixed_cav_floor: invalid type: string"):
        PlatoonJoinEnv(mixed_cav_floor="yes")
    with pytest.raises(ValueError, match=r"ttc_keep_lane_s: invalid type: string"):
        PlatoonJoinEnv(ttc_keep_lane_s="2")
    with pytest.raises(ValueError, match=r"unknown field `ttc_treshold`"):
        PlatoonJoinEnv(ttc_treshold=2.0)
    with pytest.raises(ValueError, match=r"unknown field `shield_mode`"):
        PlatoonJoinVectorEnv(num_envs=1, shield_mode="veto")
    env = PlatoonJoinEnv()
    with pytest.raises(PlatoonJoinError, match="before reset"):
        env.step(1)
    env.reset(seed=1)
    with pytest.raises(ValueError, match="action 6"):
        env.step(6)
    env.close()


def sumo_children(parent=None):
    """Pids of the SUMO processes `parent` (default: this process) started."""
    parent = os.getpid() if parent is None else parent
    return [
        int(p)
        for p in os.listdir("/proc")
        if p.isdigit() and _parent(p) == parent and _name(p).startswith("sumo")
    ]


def test_a_dead_sumo_is_a_truncation_or_an_error_never_a_hang():
    env = PlatoonJoinEnv(loads=(2000, 2000))
    try:
        env.reset(seed=2)
        children = sumo_children()
        assert children, "no SUMO child found"
        for pid in children:
            os.kill(pid, signal.SIGKILL)
        started = time.monotonic()
        try:
            _, _, _, truncated, info = env.step(3)
            assert truncated and info["fault"]
        except PlatoonJoinError as e:
            assert str(e)
        assert time.monotonic() - started < 30
        # A new SUMO on the next reset.
        obs, _ = env.reset()
        assert env.observation_space.contains(obs)
        env.step(3)
    finally:
        env.close()


def test_make_and_the_vector_env():
    env = gym.make("PlatoonJoin-v0", loads=(1500, 1500))
    obs, _ = env.reset(seed=4)
    assert obs.shape == (15,)
    env.close()

    made = gym.make_vec("PlatoonJoin-v0", num_envs=2, loads=(1500, 1500))
    assert isinstance(made, PlatoonJoinVectorEnv) and made.num_envs == 2
    made.close()

    venv = PlatoonJoinVectorEnv(num_envs=2, loads=(1500, 1500), episode_decision_steps=6)
    try:
        obs, _ = venv.reset(seed=7)
        assert obs.shape == (2, 15) and obs.dtype == np.float32
        truncations = 0
        for t in range(14):
            obs, rewards, terminated, truncated, infos = venv.step(np.array([3, 0]))
            assert obs.shape == (2, 15) and rewards.shape == (2,)
            assert venv.single_observation_space.contains(obs[0])
            if truncated.any():
                truncations += int(truncated.sum())
                i = int(np.flatnonzero(truncated)[0])
                assert infos["_final_obs"][i]
                assert infos["final_obs"][i].shape == (15,)
        assert truncations >= 2, "6-step episodes over 14 steps truncate every env"
    finally:
        venv.close()


def test_ctrl_c_stops_python_and_its_sumo(tmp_path):
    import subprocess
    import sys

    script = tmp_path / "loop.py"
    script.write_text(
        "import platoon_join, sys\n"
        "env = platoon_join.PlatoonJoinEnv()\n"
        "env.reset(seed=1)\n"
        "print('stepping', flush=True)\n"
        "while True:\n"
        "    _, _, term, trunc, _ = env.step(3)\n"
        "    if term or trunc:\n"
        "        env.reset()\n"
    )
    # A launcher that runs this suite with SIGINT ignored (`nohup ... &` from a script does)
    # passes that on, and a Python started so never raises KeyboardInterrupt; the child
    # starts with the default disposition a user's terminal gives it.
    child = subprocess.Popen(
        [sys.executable, str(script)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    try:
        assert child.stdout.readline().strip() == "stepping"
        sumo = sumo_children(child.pid)
        assert sumo, "the child runs no SUMO"
        child.send_signal(signal.SIGINT)
        _, err = child.communicate(timeout=30)
        assert child.returncode != 0 and "KeyboardInterrupt" in err
        deadline = time.monotonic() + 10
        while any(os.path.exists(f"/proc/{p}") and _name(str(p)) for p in sumo):
            assert time.monotonic() < deadline, "SUMO outlived the Python process"
            time.sleep(0.1)
    finally:
        child.kill()


def _parent(pid: str) -> int:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return int(f.read().rsplit(")", 1)[1].split()[1])
    except (OSError, ValueError, IndexError):
        return -1


def _name(pid: str) -> str:
    try:
        with open(f"/proc/{pid}/comm") as f:
            return f.read().strip()
    except OSError:
        return ""


def test_a_scenario_as_a_file_or_a_table():
    root = os.path.join(os.path.dirname(__file__), "..", "..")
    env = PlatoonJoinEnv(loads=(1000, 1000), scenario=os.path.join(root, "scenarios", "short-road.toml"))
    env.close()
    env = PlatoonJoinEnv(loads=(1000, 1000), scenario={"mixed_cav_share": 0.25, "hdv": {"car_following": "krauss"}})
    try:
        observation, _ = env.reset(seed=3)
        assert observation.shape == (15,)
    finally:
        env.close()
    with pytest.raises(ValueError, match=r"unknown field `car_folowing`"):
        PlatoonJoinEnv(scenario={"hdv": {"car_folowing": "krauss"}})
    with pytest.raises(ValueError, match=r"scenario: mixed_cav_share must be in \[0, 1\]"):
        PlatoonJoinEnv(scenario={"mixed_cav_share": 2.0})
    with pytest.raises(ValueError, match=r"cannot read scenario file"):
        PlatoonJoinEnv(scenario="no/such/file.toml")
    with pytest.raises(ValueError, match=r"mixed-lane load 2000 veh/h exceeds"):
        PlatoonJoinEnv(loads=(2000, 2000), scenario={"mixed_lane_speed_mps": 5.0})
    with pytest.raises(TypeError, match="scenario must be"):
        PlatoonJoinEnv(scenario=3)
