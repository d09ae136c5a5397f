"""The batched environment: observations equal the simulator's frames, policies run the smoke
suite to completion, results are independent of num_envs and equal the Rust-driven run's."""

import json
import os

import numpy as np
import pytest

import ferret
from conftest import sorted_lines


def turn_and_walk(obs):
    """MOVE_FORWARD unless the centre pixel sees a surface nearer than 0.6 m, then TURN_LEFT."""
    d = obs["depth"]
    h, w = d.shape[1], d.shape[2]
    c = d[:, h // 2, w // 2, 0]
    return np.where((c > 0) & (c < 0.6), 2, 1)


def run_env(num_envs, out, policy=turn_and_walk, **kw):
    env = ferret.BatchEnv("smoke", num_envs=num_envs, out=str(out), **kw)
    obs = env.reset()
    steps = 0
    while not env.finished:
        obs, done, info = env.step(policy(obs))
        steps += 1
        assert steps < 10_000
    return env


def test_observations_have_habitats_keys_dtypes_and_equal_the_simulators_frames(tmp_path):
    env = ferret.BatchEnv("smoke", num_envs=3, out=str(tmp_path))
    obs = env.reset()
    n, h, w = 3, env.height, env.width
    assert (h, w) == (120, 160)
    assert obs["rgb"].dtype == np.uint8 and obs["rgb"].shape == (n, h, w, 3)
    assert obs["depth"].dtype == np.float32 and obs["depth"].shape == (n, h, w, 1)
    assert obs["semantic"].dtype == np.uint32 and obs["semantic"].shape == (n, h, w)
    assert obs["gps"].shape == (n, 2) and obs["compass"].shape == (n, 1)
    assert obs["objectgoal"].dtype == np.int64 and obs["objectgoal"].shape == (n, 1)
    assert env.active.all()
    checked = 0
    for step in range(4):
        for i in range(n):
            if not env.active[i]:
                continue
            x, y, z, yaw, pitch = env.poses[i]
            scene = env.episode_ids[i].split(":")[0]
            rgb, depth, sem = ferret.render_view("smoke", scene, (x, y, z), yaw, pitch)
            assert np.array_equal(obs["rgb"][i], rgb)
            assert np.array_equal(obs["depth"][i], depth)
            assert np.array_equal(obs["semantic"][i], sem)
            assert obs["semantic"][i].any() and (obs["depth"][i] > 0).any()
            checked += 1
        # Look down once, so a pitched frame is compared too.
        obs, done, info = env.step(np.array([5 if step == 0 else 2] * n))
    assert checked == 12
    env.close()


def test_depth_is_normalised_as_habitat_does_when_asked(tmp_path):
    a = ferret.BatchEnv("smoke", num_envs=2, out=str(tmp_path / "m")).reset()["depth"]
    b = ferret.BatchEnv("smoke", num_envs=2, out=str(tmp_path / "n"), normalize_depth=True).reset()["depth"]
    assert b.min() >= 0.0 and b.max() <= 1.0
    np.testing.assert_allclose(b, np.clip((a - 0.5) / 4.5, 0, 1), atol=1e-6)


def test_a_random_policy_runs_the_smoke_suite_to_completion_in_the_episodes_format(tmp_path):
    rng = np.random.default_rng(0)
    env = run_env(4, tmp_path, policy=lambda obs: rng.integers(1, 4, size=4))
    done = env.episodes_done
    assert len(done) == 4
    assert sorted(json.dumps(d, separators=(",", ":")) for d in done) == sorted_lines(tmp_path)
    for d in done:
        assert {"episode_id", "success", "spl", "soft_spl", "num_steps", "status"} <= d.keys()
        assert d["status"] == "ok" and d["num_steps"] == 150


def test_turn_and_walk_gives_the_same_results_for_any_num_envs_and_as_driven_from_rust(tmp_path):
    one = run_env(1, tmp_path / "one")
    four = run_env(4, tmp_path / "four")
    assert len(one.episodes_done) == 4
    assert sorted_lines(tmp_path / "one") == sorted_lines(tmp_path / "four")
    ferret._native.rust_baseline("smoke", 2, str(tmp_path / "rust"))
    assert sorted_lines(tmp_path / "rust") == sorted_lines(tmp_path / "one")


def test_done_slots_are_refilled_and_info_carries_habitats_metric_names(tmp_path):
    env = ferret.BatchEnv("smoke", num_envs=2, out=str(tmp_path))
    obs = env.reset()
    first = list(env.episode_ids)
    seen_done = 0
    while not env.finished:
        obs, done, info = env.step(turn_and_walk(obs))
        for i in np.flatnonzero(done):
            seen_done += 1
            assert {"distance_to_goal", "success", "spl", "softspl"} <= info[i].keys()
            assert info[i]["episode_id"] in first or env.active[i] or env.finished
    assert seen_done == 4
    assert not env.active.any()
    with pytest.raises(ValueError, match="exhausted"):
        env.step(np.ones(2, dtype=np.int64))


def test_bad_actions_are_value_errors_with_ferrets_message(tmp_path):
    env = ferret.BatchEnv("smoke", num_envs=3, out=str(tmp_path))
    env.reset()
    with pytest.raises(ValueError, match=r"actions: expected shape \(3,\), got \(2,\)"):
        env.step(np.ones(2, dtype=np.int64))
    with pytest.raises(ValueError, match=r"actions: expected integer Habitat action ids, got dtype float64"):
        env.step(np.ones(3))
    with pytest.raises(ValueError, match=r"actions\[1\] = 9: not a Habitat action id"):
        env.step(np.array([1, 9, 1]))
    # Nothing moved: the next good step still works.
    obs, done, info = env.step(np.array([1, 1, 1]))
    assert not done.any()
    env.close()


def test_a_suite_file_with_a_typo_is_a_ferret_error_naming_the_field(tmp_path):
    bad = tmp_path / "bad.ron"
    bad.write_text('(name: "x", seed: 1, scenes: Generated(count: 1, seed: 1), episodes_per_scen: 1, strategies: [(name: "oracle")])')
    with pytest.raises(ferret.FerretError, match=r"bad.ron:1:\d+: .*episodes_per_scen"):
        ferret.BatchEnv(str(bad), num_envs=1, out=str(tmp_path / "o"))
    with pytest.raises(ValueError, match="sensors: `lidar`"):
        ferret.BatchEnv("smoke", num_envs=1, sensors=["lidar"], out=str(tmp_path / "p"))


def test_the_gymnasium_wrapper_has_matching_spaces(tmp_path):
    gym = pytest.importorskip("gymnasium")
    from ferret.gym import VectorEnv

    env = VectorEnv("smoke", 2, out=str(tmp_path))
    obs, info = env.reset()
    assert env.single_action_space == gym.spaces.Discrete(6)
    for k, space in env.observation_space.spaces.items():
        assert obs[k].shape == space.shape and obs[k].dtype == space.dtype, k
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample() * 0 + 1)
    assert terminated.shape == (2,) and not truncated.any()
    env.close()
