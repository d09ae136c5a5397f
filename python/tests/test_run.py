"""`ferret.run` from Python: the CLI's files and results, Python policies beside built-in
strategies, a raising policy failing only its own episodes."""

import json
import os

import numpy as np
import pytest

import ferret
from conftest import run_cli, sorted_lines
from test_env import turn_and_walk


def test_run_writes_the_same_sorted_episodes_as_the_cli(tmp_path, ferret_bin):
    results = ferret.run("smoke", out=str(tmp_path / "py"), parallel=3, threads=2)
    cli = run_cli(ferret_bin, "run", "smoke", "--out", str(tmp_path / "cli"))
    assert cli.returncode == 0, cli.stderr
    assert sorted_lines(tmp_path / "py") == sorted_lines(tmp_path / "cli")
    assert len(results) == 8 and {r["strategy"] for r in results} == {"oracle", "random"}
    for f in ("summary.json", "suite.hash", "suite.ron", "run.json", "report/report.html"):
        assert os.path.exists(tmp_path / "py" / f), f


def test_results_come_as_a_dataframe_when_pandas_is_there(tmp_path):
    pd = pytest.importorskip("pandas")
    frame = ferret.run("smoke", out=str(tmp_path), strategies=["oracle"], report=False).to_pandas()
    assert isinstance(frame, pd.DataFrame) and len(frame) == 4


def test_a_python_policy_runs_beside_the_suites_strategies(tmp_path):
    base = ferret.run("smoke", out=str(tmp_path / "base"), report=False)
    mixed = ferret.run("smoke", out=str(tmp_path / "mixed"), policies={"walker": turn_and_walk}, report=False)
    by = lambda rs, s: sorted(json.dumps(r, sort_keys=True) for r in rs if r["strategy"] == s)
    assert len(mixed) == 12
    for s in ("oracle", "random"):
        assert by(base, s) == by(mixed, s)
    walker = [r for r in mixed if r["strategy"] == "walker"]
    assert all(r["status"] == "ok" for r in walker)
    again = ferret.run("smoke", out=str(tmp_path / "again"), policies={"walker": turn_and_walk}, report=False)
    assert by(again, "walker") == by(mixed, "walker")


def test_a_raising_policy_ends_only_its_own_episodes_as_failed(tmp_path):
    def broken(obs):
        raise RuntimeError("my policy broke")

    base = ferret.run("smoke", out=str(tmp_path / "base"), report=False)
    with pytest.warns(ferret.PolicyError, match=r"4 episodes of Python policies failed; first: episode house-"):
        mixed = ferret.run("smoke", out=str(tmp_path / "mixed"), policies={"broken": broken}, report=False)
    failed = [r for r in mixed if r["strategy"] == "broken"]
    assert len(failed) == 4
    for r in failed:
        assert r["status"] == "failed_run"
        assert "policy `broken` raised RuntimeError: my policy broke" in r["error"]
    ok = sorted(json.dumps(r, sort_keys=True) for r in mixed if r["strategy"] != "broken")
    assert ok == sorted(json.dumps(r, sort_keys=True) for r in base)


def test_a_run_with_a_typo_in_its_arguments_is_a_ferret_error(tmp_path):
    with pytest.raises(ferret.FerretError, match="no_such_suite"):
        ferret.run("no_such_suite", out=str(tmp_path))
    with pytest.raises(ferret.FerretError, match="unknown strategy `nope`"):
        ferret.run("smoke", out=str(tmp_path / "x"), strategies=["nope"])
