"""Minari import and export (`python -m sgd_jax.trajectories import-minari | export-minari`).

Every dataset here is written locally by Minari's own writers (its ``DataCollector`` around a small Gymnasium env
with AntMaze's Dict observation layout, and ``create_dataset_from_buffers``), under a temporary
``MINARI_DATASETS_PATH``; nothing is downloaded. Each is imported, exported back, and compared exactly.
"""

from __future__ import annotations

import contextlib
import json
import subprocess
import sys
import warnings
from pathlib import Path

# Imported outright, not skipped when missing: the dev extra installs minari, so CI runs these tests.
import gymnasium as gym
import h5py
import minari
import numpy as np
import pytest
from gymnasium import spaces
from minari.data_collector import EpisodeBuffer

from sgd_jax.cli.trajectories import main
from sgd_jax.data import TrajectorySet, has_final_row, load, save
from sgd_jax.data.importers import export_minari, import_minari

BOX = spaces.Box(-np.inf, np.inf, (4,), np.float32)
ACT = spaces.Box(-1.0, 1.0, (2,), np.float32)


class MazeToy(gym.Env):
    """AntMaze's observation layout in miniature: ``observation`` [3], ``achieved_goal`` [2] (the planar position),
    ``desired_goal`` [2]; success (info and termination) within 0.5 of the goal, truncation after 6 steps."""

    def __init__(self) -> None:
        box = lambda n: spaces.Box(-np.inf, np.inf, (n,), np.float32)  # noqa: E731
        self.observation_space = spaces.Dict({"observation": box(3), "achieved_goal": box(2), "desired_goal": box(2)})
        self.action_space = ACT

    def _obs(self) -> dict[str, np.ndarray]:
        vel = np.array([self.t, self.t * 0.5, -1.0], np.float32)
        return {"observation": vel, "achieved_goal": self.pos.copy(), "desired_goal": self.goal.copy()}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t, self.pos = 0, self.np_random.uniform(-0.1, 0.1, 2).astype(np.float32)
        self.goal = np.array([1.0, 0.5], np.float32)
        return self._obs(), {"success": False}

    def step(self, action):
        self.t += 1
        self.pos = (self.pos + 0.5 * np.asarray(action, np.float32)).astype(np.float32)
        success = bool(np.linalg.norm(self.pos - self.goal) < 0.5)
        return self._obs(), float(success) - 0.1, success, self.t >= 6, {"success": success}


@pytest.fixture
def home(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A fresh MINARI_DATASETS_PATH (where Minari's writers put datasets)."""
    path = tmp_path / "minari"
    path.mkdir()
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(path))
    return path


@contextlib.contextmanager
def quiet():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Minari's reminders (no author, no code link, no eval env)
        yield


def collect_maze(home: Path, episodes: int = 4) -> Path:
    """A Dict-observation dataset recorded by Minari's DataCollector, infos (success) included."""
    rng = np.random.default_rng(0)
    env = minari.DataCollector(MazeToy(), record_infos=True, data_format="hdf5")
    with quiet():
        for i in range(episodes):
            env.reset(seed=i)
            done = False
            while not done:
                towards = i % 2 == 0  # even episodes head for the goal (succeed), odd ones away (truncated)
                a = np.array([0.6, 0.3] if towards else [-0.5, 0.2], np.float32) + rng.normal(0, 0.05, 2)
                _, _, term, trunc, _ = env.step(np.clip(a, -1, 1).astype(np.float32))
                done = term or trunc
        env.create_dataset("toy/maze-v0", algorithm_name="scripted")
    env.close()
    return home / "toy" / "maze-v0"


def buffers_dataset(home: Path, dataset_id: str, episodes: list[dict], *, obs=BOX, act=ACT) -> Path:
    """A dataset written by minari.create_dataset_from_buffers from ``EpisodeBuffer`` fields."""
    with quiet():
        minari.create_dataset_from_buffers(
            dataset_id, [EpisodeBuffer(**ep) for ep in episodes], observation_space=obs, action_space=act
        )
    return home / dataset_id


def flat_episode(steps: int, seed: int, *, term_at: tuple[int, ...] = (), trunc_at: tuple[int, ...] = (), act=ACT):
    rng = np.random.default_rng(seed)
    term, trunc = np.zeros(steps, bool), np.zeros(steps, bool)
    term[list(term_at)], trunc[list(trunc_at)] = True, True
    discrete = isinstance(act, spaces.Discrete)
    return {
        "observations": rng.normal(size=(steps + 1, 4)).astype(np.float32),
        "actions": rng.integers(0, act.n, steps) if discrete else rng.uniform(-1, 1, (steps, 2)).astype(np.float32),
        "rewards": rng.normal(size=steps),
        "terminations": term,
        "truncations": trunc,
        "infos": {"xy": rng.normal(size=(steps + 1, 2)).astype(np.float32), "gear": np.arange(steps + 1)},
    }


def cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    status = main(list(argv))
    out = capsys.readouterr()
    return status, out.out, out.err


# --------------------------------------------------------------------------------------------------
# Import


def test_import_dict_observations(home: Path) -> None:
    src = collect_maze(home)
    source = list(minari.MinariDataset(src / "data"))
    tset = import_minari(src, "antmaze_toy", obs_keys=["observation", "achieved_goal"])
    assert tset.num_trajectories == len(source) and has_final_row(tset)
    assert list(tset.lengths) == [len(ep) + 1 for ep in source]
    for i, ep in enumerate(source):
        traj = tset.trajectory(i)
        want = np.concatenate([ep.observations["observation"], ep.observations["achieved_goal"]], axis=1)
        np.testing.assert_array_equal(traj["obs"], want)
        np.testing.assert_array_equal(traj["action"][:-1], ep.actions)
        np.testing.assert_array_equal(traj["action"][-1], 0)
        np.testing.assert_array_equal(traj["reward"], np.concatenate([[0.0], ep.rewards]))
        np.testing.assert_array_equal(traj["terminated"], np.concatenate([[False], ep.terminations]))
        np.testing.assert_array_equal(traj["truncated"], np.concatenate([[False], ep.truncations]))
        np.testing.assert_array_equal(traj["xy"], ep.observations["achieved_goal"])
        assert tset.success[i] == bool(ep.infos["success"].any()) == (i % 2 == 0)
        assert tset.returns[i] == pytest.approx(float(ep.rewards.sum()))
    gen = tset.generator
    assert gen["kind"] == "import" and gen["source_format"] == "minari" and gen["dataset_id"] == "toy/maze-v0"
    assert gen["obs_keys"] == ["observation", "achieved_goal"] and gen["success_from"] == "infos/success"
    assert gen["xy_from"] == "observations/achieved_goal" and gen["task_check"] == {"registered": False}
    assert "sub-goal discovery" in gen["use"] and json.loads(gen["observation_space"])["type"] == "Dict"
    assert [p["key"] for p in tset.obs_spec["minari_keys"]] == ["observation", "achieved_goal"]
    # Without --obs-keys every key is taken, in the dataset's (sorted) order.
    every = import_minari(src / "data", "antmaze_toy")  # the dataset's data/ folder serves as well
    assert every.generator["obs_keys"] == ["achieved_goal", "desired_goal", "observation"]
    assert every.fields["obs"].shape[1] == 7


def test_boundaries_split_and_discrete_actions(home: Path) -> None:
    act = spaces.Discrete(3)
    episodes = [
        flat_episode(7, 0, term_at=(2, 6), act=act),  # an inner termination: two trajectories, rows 0..3 and 3..7
        flat_episode(4, 1, trunc_at=(3,), act=act),
        flat_episode(3, 2, act=act),  # no flag on its last step: kept, as it ended
    ]
    src = buffers_dataset(home, "flat/discrete-v0", episodes, act=act)
    tset = import_minari(src, "flat")
    assert list(tset.lengths) == [4, 5, 5, 4] and tset.generator["episodes_split"] == 1
    assert tset.generator["source_episodes"] == [0, 0, 1, 2] and tset.success is None
    assert tset.fields["action"].dtype == np.int32 and tset.fields["action"].shape == (18,)
    np.testing.assert_array_equal(tset.trajectory(0)["obs"], episodes[0]["observations"][0:4])
    np.testing.assert_array_equal(tset.trajectory(1)["obs"], episodes[0]["observations"][3:8])
    np.testing.assert_array_equal(tset.trajectory(1)["action"][:-1], episodes[0]["actions"][3:7])
    assert tset.trajectory(0)["terminated"][-1] and tset.trajectory(1)["terminated"][-1]
    assert not tset.trajectory(3)["terminated"].any() and not tset.trajectory(3)["truncated"].any()
    np.testing.assert_array_equal(tset.trajectory(2)["xy"], episodes[1]["infos"]["xy"])
    np.testing.assert_array_equal(tset.trajectory(3)["gear"], episodes[2]["infos"]["gear"])
    assert tset.returns[1] == pytest.approx(float(episodes[0]["rewards"][3:].sum()))


# --------------------------------------------------------------------------------------------------
# Round trips


def test_minari_to_set_to_minari_is_exact(home: Path, tmp_path: Path, capsys, monkeypatch) -> None:
    src = collect_maze(home)
    status, out, err = cli(capsys, "import-minari", str(src), str(tmp_path / "set"), "--task", "antmaze_toy",
                           "--obs-keys", "observation,achieved_goal")  # fmt: skip
    assert status == 0, err
    assert json.loads(out)["num_trajectories"] == 4 and err == ""
    exports = tmp_path / "exports"
    status, out, err = cli(capsys, "export-minari", str(tmp_path / "set"), str(exports / "maze_again-v0"))
    assert status == 0, err
    summary = json.loads(out)
    assert summary["load"]["minari.load_dataset"] == "maze_again-v0" and summary["dropped_last_actions"] is False
    monkeypatch.setenv("MINARI_DATASETS_PATH", summary["load"]["MINARI_DATASETS_PATH"])
    again, source = list(minari.load_dataset("maze_again-v0")), list(minari.MinariDataset(src / "data"))
    assert len(again) == len(source)
    for a, s in zip(again, source, strict=True):
        want = np.concatenate([s.observations["observation"], s.observations["achieved_goal"]], axis=1)
        np.testing.assert_array_equal(a.observations, want)
        for name in ("actions", "rewards", "terminations", "truncations"):
            np.testing.assert_array_equal(getattr(a, name), getattr(s, name))
            assert getattr(a, name).dtype == getattr(s, name).dtype
        np.testing.assert_array_equal(a.infos["xy"], s.observations["achieved_goal"])
        assert a.infos["success"].any() == s.infos["success"].any()
    ds = minari.load_dataset("maze_again-v0")
    assert ds.action_space == ACT and ds.observation_space.shape == (5,) and ds.total_steps == sum(map(len, source))


def test_set_to_minari_to_set(home: Path, tmp_path: Path) -> None:
    """An RL set (rows (s_t, a_t), no final state): the export keeps every state and drops each last action."""
    rng = np.random.default_rng(3)
    trajs = [
        {"obs": rng.normal(size=(n, 5)), "action": rng.uniform(-1, 1, (n, 2)), "xy": rng.normal(size=(n, 2)),
         "ring": np.arange(n) // 3}
        for n in (6, 9, 2)
    ]  # fmt: skip
    tset = TrajectorySet.from_list(
        trajs, task="ant_target", returns=[1.0, 0.0, 1.0], success=[True, False, True], generator={"kind": "a2c"}
    )
    summary = export_minari(tset, tmp_path / "out" / "rl-v3")
    assert summary["dropped_last_actions"] is True and summary["steps"] == 14 and summary["dataset_id"] == "rl-v3"
    episodes = list(minari.MinariDataset(tmp_path / "out" / "rl-v3" / "data"))
    assert [len(e) for e in episodes] == [5, 8, 1]
    assert [bool(e.terminations[-1]) for e in episodes] == [True, False, True]
    assert [float(e.rewards.sum()) for e in episodes] == [1.0, 0.0, 1.0]
    back = import_minari(tmp_path / "out" / "rl-v3", "ant_target")
    np.testing.assert_array_equal(back.fields["obs"], tset.fields["obs"])
    np.testing.assert_array_equal(back.fields["xy"], tset.fields["xy"])
    np.testing.assert_array_equal(back.fields["ring"], tset.fields["ring"])
    for i in range(3):
        np.testing.assert_array_equal(back.trajectory(i)["action"][:-1], tset.trajectory(i)["action"][:-1])
    assert back.returns == tset.returns and back.success == tset.success and has_final_row(back)
    assert back.generator["exported_from"]["generator"] == {"kind": "a2c"}
    assert "success" not in back.fields  # the flag, not a field


def test_final_row_set_round_trip_keeps_rewards(tmp_path: Path) -> None:
    """An MPC-style set (states s_0..s_T, reward[t] of the step into s_t) round-trips without loss."""
    rng = np.random.default_rng(4)
    rows = "T + 1 per trajectory: states s_0..s_T; action[T] is padding (0, no-op)"
    trajs = []
    for n in (4, 7):
        reward = rng.normal(size=n).astype(np.float32)
        reward[0] = 0
        action = rng.integers(0, 5, n).astype(np.int32)
        action[-1] = 0
        trajs.append({"obs": rng.normal(size=(n, 6)), "action": action, "reward": reward})
    tset = TrajectorySet.from_list(
        trajs, task="ball_maze", task_config={"size": 3}, success=[True, False], extra={"rows": rows}
    )
    export_minari(tset, tmp_path / "mpc-v0")
    back = import_minari(tmp_path / "mpc-v0", "ball_maze")
    for name in ("obs", "action", "reward"):
        np.testing.assert_array_equal(back.fields[name], tset.fields[name])
        assert back.fields[name].dtype == tset.fields[name].dtype
    assert back.task_config == {"size": 3} and back.success == (True, False)
    assert back.returns == pytest.approx([float(r.sum()) for r in tset.split("reward")])
    episodes = list(minari.MinariDataset(tmp_path / "mpc-v0" / "data"))
    assert [bool(e.terminations[-1]) for e in episodes] == [True, False]
    assert episodes[0].infos.keys() == {"success"}


# --------------------------------------------------------------------------------------------------
# Errors: one line, exit 2, nothing written


def _broken_empty_episode(home: Path) -> Path:
    src = buffers_dataset(home, "broken/empty-v0", [flat_episode(3, 0, trunc_at=(2,)), flat_episode(1, 1)])
    with h5py.File(src / "data" / "main_data.hdf5", "a") as f:  # Minari's writer cannot write an empty episode
        group = f["episode_1"]
        for name, shape, dtype in [("observations", (1, 4), "f4"), ("actions", (0, 2), "f4"), ("rewards", (0,), "f8"),
                                   ("terminations", (0,), bool), ("truncations", (0,), bool)]:  # fmt: skip
            del group[name]
            group.create_dataset(name, shape=shape, dtype=dtype)
    return src


def _missing_episode(home: Path) -> Path:
    src = buffers_dataset(home, "broken/missing-v0", [flat_episode(3, 0), flat_episode(2, 1)])
    with h5py.File(src / "data" / "main_data.hdf5", "a") as f:
        del f["episode_1"]
    return src


def _nan_observation(home: Path) -> Path:
    episode = flat_episode(5, 0, trunc_at=(4,))
    episode["observations"][3, 1] = np.nan
    return buffers_dataset(home, "broken/nan-v0", [flat_episode(2, 1, term_at=(1,)), episode])


CASES = {
    "not a dataset": (lambda home: home, [], ["not a Minari dataset", "metadata.json"]),
    "missing": (lambda home: home / "nope", [], ["no such directory"]),
    "unknown key": (collect_maze, ["--obs-keys", "observation,goal"], ["'goal'", "no such key", "desired_goal [2]"]),
    "keys of a Box": (lambda h: buffers_dataset(h, "b-v0", [flat_episode(2, 0)]), ["--obs-keys", "x"], ["Dict"]),
    "wrong size": (
        collect_maze,
        ["--task", "point_mass"],
        ["shape [7]", "task 'point_mass' observes [2]", "achieved_goal [2], desired_goal [2], observation [3]"],
    ),
    "wrong size, a Box": (
        lambda h: buffers_dataset(h, "b-v0", [flat_episode(2, 0)]),
        ["--task", "point_mass"],
        ["are a Box [4]; task 'point_mass' observes [2]", "a task name of your own"],
    ),
    "empty episode": (_broken_empty_episode, [], ["episode 1", "empty (0 steps"]),
    "missing episode": (_missing_episode, [], ["missing-v0/data", "an unreadable episode", "episode_1"]),
    "nan": (_nan_observation, [], ["episode 1", "observations contain NaN at step 3"]),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_import_bad_input(case: str, home: Path, tmp_path: Path, capsys) -> None:
    make, flags, words = CASES[case]
    src = make(home)
    task = [] if "--task" in flags else ["--task", "mine"]
    status, out, err = cli(capsys, "import-minari", str(src), str(tmp_path / "set"), *task, *flags)
    assert status == 2 and out == "" and err.startswith("error: ") and err.count("\n") == 1, err
    assert all(w in err for w in words), err
    assert not (tmp_path / "set").exists() and not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_import_fitting_task_and_existing_target(home: Path, tmp_path: Path, capsys) -> None:
    src = collect_maze(home)
    dst = tmp_path / "set"
    status, out, err = cli(capsys, "import-minari", str(src), str(dst), "--task", "point_mass",
                           "--obs-keys", "achieved_goal")  # fmt: skip
    assert status == 0 and err == "", err
    check = json.loads(out)["task_check"]
    assert check == {"registered": True, "obs_fits": True, "actions_fit": True,
                     "task_action": {"kind": "continuous", "size": 2}}  # fmt: skip
    status, out, err = cli(capsys, "import-minari", str(src), str(dst), "--task", "other")
    assert status == 2 and "already exists" in err and load(dst).task == "point_mass"
    assert cli(capsys, "import-minari", str(src), str(dst), "--task", "other", "--overwrite")[0] == 0
    assert load(dst).task == "other"


def test_export_bad_input(tmp_path: Path, capsys) -> None:
    d = save(TrajectorySet.from_list([{"obs": np.ones((3, 2)), "action": np.zeros((3, 1))}], task="t"), tmp_path / "s")
    (tmp_path / "taken").mkdir()
    status, out, err = cli(capsys, "export-minari", str(d), str(tmp_path / "taken"))
    assert status == 2 and "already exists" in err and out == ""
    status, out, err = cli(capsys, "export-minari", str(d), str(tmp_path / "x"), "--dataset-id", "no version")
    assert status == 2 and "name-vN" in err and not (tmp_path / "x").exists()
    short = TrajectorySet.from_list([{"obs": np.ones((1, 2)), "action": np.zeros((1, 1))}], task="t")
    status, out, err = cli(capsys, "export-minari", str(save(short, tmp_path / "short")), str(tmp_path / "y"))
    assert status == 2 and "trajectory 0 has one row" in err and not (tmp_path / "y").exists()
    status, out, err = cli(capsys, "export-minari", str(tmp_path / "nope"), str(tmp_path / "z"))
    assert status == 2 and "no such directory" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s", "short", "taken"]


def test_export_failure_mid_write_leaves_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from sgd_jax.data.importers import minari_export

    tset = TrajectorySet.from_list([{"obs": np.ones((3, 2)), "action": np.zeros((3, 1))}] * 3, task="t")
    real = minari_export._episode

    def fail_on_the_second(tset, i, plan):
        if i == 1:
            raise RuntimeError("disk gone")
        return real(tset, i, plan)

    monkeypatch.setattr(minari_export, "_episode", fail_on_the_second)
    with pytest.raises(RuntimeError, match="disk gone"):
        export_minari(tset, tmp_path / "out-v0")
    assert list(tmp_path.iterdir()) == []


def test_without_minari_exit_3(tmp_path: Path, capsys, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "minari", None)  # `import minari` then raises ImportError
    status, out, err = cli(capsys, "import-minari", str(tmp_path), str(tmp_path / "set"), "--task", "t")
    assert status == 2 and "not a Minari dataset" in err  # the folder is checked first
    (tmp_path / "data").mkdir()
    meta = {"observation_space": "{}", "action_space": "{}", "data_format": "hdf5"}
    (tmp_path / "data" / "metadata.json").write_text(json.dumps(meta))
    status, out, err = cli(capsys, "import-minari", str(tmp_path), str(tmp_path / "set"), "--task", "t")
    assert status == 3 and 'pip install -e ".[minari]"' in err and not (tmp_path / "set").exists()


def test_arrow_dataset_without_pyarrow_exit_3(home: Path, tmp_path: Path, capsys, monkeypatch) -> None:
    src = buffers_dataset(home, "arrowish-v0", [flat_episode(2, 0)])
    meta_file = src / "data" / "metadata.json"
    meta_file.write_text(meta_file.read_text().replace('"data_format": "hdf5"', '"data_format": "arrow"'))
    monkeypatch.setitem(sys.modules, "pyarrow", None)
    monkeypatch.delitem(sys.modules, "minari.dataset._storages.arrow_storage", raising=False)
    status, out, err = cli(capsys, "import-minari", str(src), str(tmp_path / "set"), "--task", "t")
    assert status == 3 and "'arrow' storage cannot be read here" in err and "pyarrow" in err, err


def test_minari_is_imported_only_by_its_commands() -> None:
    code = "import sys, sgd_jax.cli.trajectories; print({'minari', 'gymnasium', 'h5py'} & set(sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "set()", out.stdout + out.stderr
