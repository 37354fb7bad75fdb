"""Sweeps on Dask (issue 16): serial and distributed runs agree record for record, a
killed worker or driver loses nothing and counts nothing twice, a cut-short results file
is repaired.  Every cluster is local, on loopback, and closed in a finally."""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from ubot.sweep import read_rows, run_sweep, stable, trial_specs
from ubot.sweep import table51
from ubot.sweep.driver import local_client
from ubot.sweep.results import ResultsFile
from ubot.sweep.stats import logistic_f50, wilson

ROOT = Path(__file__).resolve().parents[1]
TIMEOUT = 90.0  # [s] a bound on every wait below, never a condition of the assertion


def _specs(trials: int, sizes=(30, 60)):
    ns = argparse.Namespace(sizes=list(sizes), methods=["random", "abp"], max_actions=30, model_seed=0)
    return trial_specs(table51.configs(ns), trials, 0, table51.SEED_FIELDS)


def _stable(path) -> dict:
    return {r["key"]: stable(r) for r in read_rows(path)}


def _keys_in_file(path) -> list[str]:
    return [json.loads(line)["key"] for line in Path(path).read_text().splitlines() if line.strip()]


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The serial run of the sweeps below: key -> stable fields."""
    path = tmp_path_factory.mktemp("serial") / "table51.jsonl"
    report = run_sweep("table51", _specs(8, (30, 60, 120)), path, workers=0, progress=False)
    assert report.complete and report.written == 48
    return _stable(path)


@pytest.fixture
def cluster2():
    client, cluster = local_client(2)
    try:
        client.wait_for_workers(2, timeout=TIMEOUT)
        yield client
    finally:
        client.close()
        cluster.close()


def test_trial_seeds_depend_on_the_trial_only():
    """A trial's seed is the same whatever else is in the sweep, and ABP and the random
    policy meet the same seed for the same size and index (they are paired)."""
    full = {s.key: s.seed for s in _specs(4, (30, 60, 120))}
    part = {s.key: s.seed for s in _specs(2, (60,))}
    assert all(full[k] == v for k, v in part.items())
    by = {(s.config["size"], s.config["method"], s.trial): s.seed for s in _specs(4, (30, 60))}
    assert all(by[(z, "abp", i)] == by[(z, "random", i)] for z in (30, 60) for i in range(4))
    assert len({by[(z, "abp", i)] for z in (30, 60) for i in range(4)}) == 8
    assert {s.seed for s in trial_specs(table51.configs(argparse.Namespace(
        sizes=[30], methods=["abp"], max_actions=30, model_seed=0)), 3, 1, table51.SEED_FIELDS)}.isdisjoint(
        by.values()), "another root seed must give other trial seeds"


def test_two_workers_equal_the_serial_run_record_for_record(cluster2, reference, tmp_path):
    path = tmp_path / "table51.jsonl"
    report = run_sweep("table51", _specs(8, (30, 60, 120)), path, client=cluster2, chunk=3, progress=False)
    assert report.complete and not report.failed, report.summary()
    rows = read_rows(path)
    pids = {r["pid"] for r in rows}
    assert os.getpid() not in pids and len(pids) == 2, f"trials should run on both workers, ran on {pids}"
    got = _stable(path)
    assert got.keys() == reference.keys()
    diff = [k for k in got if got[k] != reference[k]]
    assert not diff, f"records differ from the serial run: {diff[:3]}"


def test_a_worker_killed_mid_sweep_loses_no_trial_and_counts_none_twice(cluster2, reference, tmp_path):
    path = tmp_path / "table51.jsonl"
    killed = {}

    def kill_a_busy_worker(row, report):
        if killed:
            return
        busy = {addr: keys for addr, keys in cluster2.processing().items() if keys}
        assert busy, "no worker had a task in flight to kill"
        addr, keys = next(iter(busy.items()))
        pid = cluster2.run(os.getpid, workers=[addr])[addr]
        os.kill(pid, signal.SIGKILL)
        # the first trial of each chunk on that worker (task keys: sweep|first trial|run tag)
        killed.update(pid=pid, in_flight=[str(k).split("|")[1] for k in keys])

    report = run_sweep("table51", _specs(8, (30, 60, 120)), path, client=cluster2, chunk=4, progress=False,
                       on_row=kill_a_busy_worker)
    assert killed, "the worker was never killed"
    assert report.complete and not report.failed, report.summary()
    keys = _keys_in_file(path)
    assert len(keys) == len(set(keys)) == 48, "every trial exactly once"
    assert _stable(path) == reference
    by_key = {r["key"]: r for r in read_rows(path)}
    assert killed["in_flight"] and all(by_key[k]["pid"] != killed["pid"] for k in killed["in_flight"]), \
        "the chunks the killed worker held were to be run again elsewhere"


def _sweep_command(out: Path) -> list[str]:
    return [sys.executable, "-m", "ubot.cli", "sweep", "table51", "--workers", "1", "--chunk", "1",
            "--trials", "8", "--sizes", "30", "60", "120", "--out", str(out), "--no-progress"]


def _env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [env.get("PYTHONPATH")])])
    return env


def test_an_interrupted_sweep_resumes_to_the_same_records(reference, tmp_path):
    path = tmp_path / "table51.jsonl"
    proc = subprocess.Popen(_sweep_command(tmp_path), env=_env(), start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + TIMEOUT
        while time.monotonic() < deadline and proc.poll() is None:
            if path.exists() and path.read_bytes().count(b"\n") >= 5:
                break
            time.sleep(0.005)
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)  # the driver and its worker processes (one session)
        except ProcessLookupError:
            pass
        proc.wait(timeout=TIMEOUT)
    for _ in range(1000):  # the group's worker processes go with the driver
        try:
            os.killpg(proc.pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.01)
    else:
        pytest.fail(f"processes of the killed sweep (group {proc.pid}) are still running")
    n_before = path.read_bytes().count(b"\n")
    assert 5 <= n_before < 48, f"the driver was to be killed mid-sweep, but {n_before} of 48 rows were written"

    done = subprocess.run(_sweep_command(tmp_path), env=_env(), capture_output=True, text=True, timeout=TIMEOUT)
    assert done.returncode == 0, done.stderr[-2000:]
    assert f"{48 - n_before} run now" in done.stdout and f"{n_before} already there" in done.stdout, done.stdout
    keys = _keys_in_file(path)
    assert len(keys) == len(set(keys)) == 48
    assert _stable(path) == reference


def test_a_cut_short_last_line_is_rerun_not_dropped(reference, tmp_path):
    specs = _specs(8, (30, 60, 120))
    path = tmp_path / "table51.jsonl"
    run_sweep("table51", specs[:10], path, workers=0, progress=False)
    data = path.read_bytes()
    lines = data.splitlines(keepends=True)
    cut_key = json.loads(lines[-1])["key"]
    path.write_bytes(b"".join(lines[:-1]) + lines[-1][:40])  # a crash mid-write
    report = run_sweep("table51", specs, path, workers=0, progress=False)
    assert report.recovery is not None and report.recovery.line == 10, report.recovery
    assert report.already_done == 9 and report.written == 39 and report.complete
    assert path.with_name("table51.jsonl.broken").read_bytes() == lines[-1][:40] + b"\n"
    keys = _keys_in_file(path)
    assert len(keys) == len(set(keys)) == 48 and cut_key in keys
    assert _stable(path) == reference


def test_a_whole_last_row_without_its_newline_is_kept(tmp_path):
    path = tmp_path / "table51.jsonl"
    specs = _specs(1, (30,))
    run_sweep("table51", specs, path, workers=0, progress=False)
    path.write_bytes(path.read_bytes().rstrip(b"\n"))
    report = run_sweep("table51", specs, path, workers=0, progress=False)
    assert report.recovery is None and report.already_done == 2 and report.written == 0
    assert path.read_bytes().endswith(b"}\n") and len(_keys_in_file(path)) == 2


def test_a_broken_row_before_the_last_is_refused_with_its_line(tmp_path):
    path = tmp_path / "table51.jsonl"
    specs = _specs(2, (30,))
    run_sweep("table51", specs, path, workers=0, progress=False)
    lines = path.read_bytes().splitlines(keepends=True)
    path.write_bytes(lines[0] + b'{"key": "x"}\n' + b"".join(lines[1:]))
    with pytest.raises(ValueError, match=r"table51\.jsonl:2: broken row \(missing field"):
        run_sweep("table51", specs, path, workers=0, progress=False)
    with pytest.raises(OSError, match="locked: another sweep"):
        with ResultsFile(tmp_path / "held.jsonl", "table51"):
            ResultsFile(tmp_path / "held.jsonl", "table51").open()


def test_the_table51_plot_has_a_bar_per_cell(reference, tmp_path):
    rows = list(reference.values())
    cells = table51.summary(rows)
    assert [(c["size"], c["method"], c["n"]) for c in cells] == [
        (s, m, 8) for s in (30, 60, 120) for m in ("abp", "random")]
    for c in cells:
        mean, lo, hi = c["actions"]
        assert lo <= mean <= hi
    out = tmp_path / "t51.svg"
    table51.plot(rows, out)
    assert out.read_text().count("<svg") == 1


def test_survival_intervals_cover_a_known_curve():
    """Wilson against a hand value; the logistic f50 of outcomes drawn from a known
    curve lies near it, its interval covers it; perfectly separated data give the gap."""
    lo, hi = wilson(8, 10)
    assert abs(lo - 0.4902) < 1e-3 and abs(hi - 0.9433) < 1e-3
    rng = np.random.default_rng(3)
    force = np.repeat(np.arange(100.0, 501.0, 50.0), 40)
    survived = rng.random(force.size) < 1 / (1 + np.exp((force - 300.0) / 30.0))
    fit = logistic_f50(force, survived)
    assert fit.lo < 300.0 < fit.hi and abs(fit.f50 - 300.0) < 15 and fit.hi - fit.lo < 40, fit
    step = logistic_f50(np.repeat([100.0, 200.0, 300.0], 20), np.repeat([1, 1, 0], 20))
    assert 195 <= step.lo < 205 and 295 < step.hi <= 305 and abs(step.f50 - 250) < 2, step


@pytest.mark.slow
def test_a_push_survival_trial_is_a_pure_function_of_config_and_seed():
    """Two runs of the same trial give the same record; a light push is survived and a
    heavy one is not (uBot-6, LQR, ~2.5 s simulated each)."""
    from ubot.sweep import push_survival

    config = {"variant": "ubot6", "controller": "lqr", "force": 50.0, "push_duration": 0.1, "recover": 2.0}
    a = push_survival.trial(config, 12345)
    assert a == push_survival.trial(config, 12345)
    assert a["survived"] and 0.3 <= a["t_push"] <= 0.8 and -2 <= a["tilt_deg"] <= 2
    heavy = push_survival.trial({**config, "force": 600.0}, 12345)
    assert not heavy["survived"] and heavy["t_push"] == a["t_push"], "same seed, same draws, other force"


def test_push_survival_curves_and_plot_from_rows(tmp_path):
    """Synthetic rows (no simulation): the curve counts per force, the fit brackets the
    step, a case that never falls has no 50% force, and the figure is written."""
    from ubot.sweep import push_survival

    def row(controller, force, i, survived):
        return {"key": f"{controller}/{force}/{i}", "sweep": "push-survival", "trial": i, "seed": i,
                "config": {"variant": "ubot7", "controller": controller, "force": force, "push_duration": 0.1,
                           "recover": 2.0},
                "record": {"survived": survived, "max_pitch_error_deg": 1.0, "t_push": 0.5, "tilt_deg": 0.0,
                           "max_raw_torque_Nm": None}}

    rows = [row("lqr", f, i, f < 300 or (f == 300 and i < 5)) for f in (200.0, 300.0, 400.0) for i in range(10)]
    rows += [row("mpc", f, i, True) for f in (200.0, 300.0) for i in range(10)]
    c = push_survival.curves(rows)
    assert c[("ubot7", "lqr")]["k"] == [10, 5, 0] and c[("ubot7", "lqr")]["n"] == [10, 10, 10]
    fit = c[("ubot7", "lqr")]["fit"]
    assert 200 < fit.lo < fit.f50 < fit.hi < 400 and abs(fit.f50 - 300) < 20, fit
    assert c[("ubot7", "mpc")]["fit"] is None, "a case that never fell has no 50% force inside the sweep"
    figures = push_survival.plot(rows, tmp_path / "ps.png")
    assert (tmp_path / "ps.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert set(figures) == {"ubot7_lqr_f50_N"}


@pytest.mark.parametrize("command", ["sweep", "plot"])
def test_every_sweep_has_its_help(command, capsys):
    from ubot.cli import build_parser
    from ubot.sweep import SWEEPS

    for name in SWEEPS:
        with pytest.raises(SystemExit) as exit_:
            build_parser().parse_args([command, name, "--help"])
        assert exit_.value.code == 0
        out = capsys.readouterr().out
        assert ("--workers" in out and "--scheduler" in out) if command == "sweep" else "--results" in out, out


def test_a_batch_writes_each_new_key_once_and_a_foreign_row_refuses_it_whole(tmp_path):
    path = tmp_path / "table51.jsonl"
    specs = _specs(2, (30,))
    run_sweep("table51", specs[:1], path, workers=0, progress=False)
    rows = read_rows(path)
    mine = {**rows[0], "key": "table51|fresh"}
    with ResultsFile(path, "table51") as rf:
        # a key already in the file, a fresh one, and the fresh one again in the same batch
        assert rf.append_many([rows[0], mine, dict(mine)]) == [False, True, False]
        assert rf.duplicates_skipped == 2
        before = path.read_bytes()
        with pytest.raises(ValueError, match="is from sweep 'push-survival', not 'table51'"):
            rf.append_many([{**mine, "key": "table51|other"}, {**mine, "key": "p|1", "sweep": "push-survival"}])
        assert path.read_bytes() == before and "table51|other" not in rf.rows
    assert _keys_in_file(path).count("table51|fresh") == 1 and len(_keys_in_file(path)) == 2
