"""CLI conventions: --version, shell completion, whole tables when piped, --json, counts."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from importlib import metadata

import pytest

from mlauvv.cli import main

SPEC = "synthetic:seed=0,frames=3,end=3,width=320,cell=0.04"


def _mlauvv(*argv, env_extra=None, drop_columns=True):
    env = {k: v for k, v in os.environ.items() if not (drop_columns and k in ("COLUMNS", "LINES"))}
    env.update(env_extra or {})
    code = "import sys; from mlauvv.cli import main; sys.exit(main(sys.argv[1:]))"
    return subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True,
                          env=env, timeout=600)  # fmt: skip


def test_version(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"mlauvv {metadata.version('mlauvv')}"


def test_shell_completion_script_and_completions():
    # In a fresh process, as a user's shell runs it: in process, under capsys, the script came
    # out empty in some loaded full-suite runs and whole alone (cause not found).
    r = _mlauvv("--show-completion", "bash")
    assert r.returncode == 0, r.stderr
    script = r.stdout
    assert "_MLAUVV_COMPLETE" in script and "complete" in script, (r.stdout, r.stderr)
    # What the installed script asks for when the user types "mlauvv fl<TAB>".
    r = _mlauvv(
        env_extra={
            "_MLAUVV_COMPLETE": "complete_bash",
            "COMP_WORDS": "mlauvv fl",
            "COMP_CWORD": "1",
        }
    )
    # The subprocess's stderr in the message: this check failed in some loaded full-suite runs
    # and passed alone, and the cause was never seen.
    assert set(r.stdout.split()) == {"flight", "fly"}, (r.returncode, r.stdout, r.stderr)
    r = _mlauvv(
        env_extra={
            "_MLAUVV_COMPLETE": "complete_bash",
            "COMP_WORDS": "mlauvv ex",
            "COMP_CWORD": "1",
        }
    )
    assert "export" in r.stdout.split(), (r.returncode, r.stdout, r.stderr)


def test_piped_tables_are_not_cut_to_80_columns():
    r = _mlauvv("land", SPEC, "--box", "safe")
    assert r.returncode == 0, r.stderr
    assert "…" not in r.stdout
    assert max(len(line) for line in r.stdout.splitlines()) > 80  # the table kept its width
    r = _mlauvv("plugins", "matchers")
    assert "normalised cross-correlation (TM_CCOEFF_NORMED)" in r.stdout


def _json(capsys, argv):
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert out.count("\n") == 1  # one document, nothing else on stdout
    return json.loads(out)


def test_plugins_json(capsys):
    doc = _json(capsys, ["plugins", "--json"])
    assert doc["schema"] == "mlauvv.plugins/1"
    spaces = {s["space"]: s for s in doc["spaces"]}
    assert {"filters", "edges", "matchers", "vo", "fusers"} <= set(spaces)
    assert {"name", "origin", "description"} == set(spaces["matchers"]["plugins"][0])


def test_land_json(capsys, tmp_path):
    doc = _json(capsys, ["land", SPEC, "--json", "--out", str(tmp_path / "l.mcap")])
    assert doc["schema"] == "mlauvv.land/1" and doc["summary"]["frames"] == 3
    assert [r["distance"]["frame"] for r in doc["rows"]] == [0, 1, 2]
    assert doc["run_log"].endswith("l.mcap")


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    d = tmp_path_factory.mktemp("json")
    run = d / "run.mcap"
    r = _mlauvv("fly", "synthetic:1:small:5", "--particles", "100", "--out", str(run), "--json")
    assert r.returncode == 0, r.stderr
    return run, r.stdout


def test_fly_json(flown):
    run, out = flown
    doc = json.loads(out)
    assert doc["schema"] == "mlauvv.fly/1" and doc["frames"] == 5 and doc["run_log"] == str(run)
    methods = [r["estimator"] for r in doc["table3"]]
    assert methods[:2] == ["VO alone", "CV alone"] and methods[-1] == doc["fused"]
    assert all(set(r) == {"estimator", "mean_m", "median_m", "max_m", "rmse_m", "frames", "coverage"}
               for r in doc["table3"])  # fmt: skip


def test_replay_and_sweep_q_json(flown, capsys):
    run, _ = flown
    doc = _json(capsys, ["replay", str(run), "--json", "--seed", "0"])
    assert doc["schema"] == "mlauvv.replay/1" and doc["reproduces_log"] is True
    assert doc["max_difference_m"] == 0.0 and doc["frames"] == 5
    doc = _json(capsys, ["sweep-q", str(run), "--n", "3", "--json"])
    assert doc["schema"] == "mlauvv.sweep-q/1" and doc["q"] == [0.5, 1.5, 2.5]
    assert doc["q_star"] in doc["q"] and len(doc["mean_error_m"]) == 3
    assert doc["mean_error_at_q_star_m"] == min(doc["mean_error_m"])


def test_features_counts_feature_columns_only(tmp_path, capsys):
    out = tmp_path / "f.csv"
    assert main(["features", "synthetic:0:small:2", "--out", str(out)]) == 0
    said = capsys.readouterr().out
    header = out.read_text().splitlines()[0].split(",")
    n = len([c for c in header if c not in ("frame", "frame_name", "label")])
    assert f"2 frames x {n} features" in said
