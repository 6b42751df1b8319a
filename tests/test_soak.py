"""`rswa bench soak`: the distributed default config with faults on a schedule (actors SIGKILLed and
started again under their ids, the recorder restarted, the learner SIGKILLed and resumed), checked
against its bags and its replay; and the arithmetic of its growth and checks."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from rswa_bench.soak import SOAK_JSON, SOAK_PLOT, Schedule, checks, growth, silent_starts


def test_growth_compares_the_first_and_last_minute_after_the_warmup():
    samples = [(float(s), 100 + (50 if s < 300 else 0) + (s - 300) // 60, 10, 20) for s in range(0, 1201, 10)]
    g = growth(samples, since=300)
    assert g["from_s"] == 300 and g["to_s"] == 1200
    assert g["rss"]["first"] == pytest.approx(100.0) and g["rss"]["last"] == pytest.approx(114.0, abs=1)
    assert g["fds"]["growth"] == 0 and g["threads"]["growth"] == 0
    assert growth(samples, since=1150) is None, "under two minutes measured: no figure"


def _result(**accounting):
    acc = {"silent_starts": [], "replay_twice": 0, "recorded_twice": 0,
           "replay": 100, "lost_after_the_learner_was_back": 0} | accounting
    return {"finished": False, "stopped_by_soak": True, "learner_exit": 0, "env_steps": 100,
            "starts": {"actor-0": 2}, "accounting": acc, "growth": {}, "minutes": 1.0, "ran_s": 75.0}


@pytest.mark.parametrize("change, failed", [
    ({}, None), ({"replay_twice": 1}, "accepted_once"), ({"lost_after_the_learner_was_back": 3}, "accepted_once"),
    ({"replay": 99}, "accepted_once"), ({"silent_starts": [{"actor": "actor-0", "started_s": 20.0}]}, "rejoined")])
def test_each_soak_check_fails_on_its_own_fault(change, failed):
    result = checks(_result(**change))
    assert [k for k, v in result.items() if v is False] == ([failed] if failed else [])
    assert result["rss_within_5_percent"] is None, "a soak shorter than its warmup does not measure growth"


def test_a_budget_that_ends_before_the_schedule_fails_the_soak():
    """Its later faults never happened: the soak says so rather than pass on what it did not test."""
    result = _result()
    result |= {"ran_s": 38.2, "minutes": 2.0, "finished": True, "stopped_by_soak": False}  # a budget done at 38 s
    assert [k for k, v in checks(result).items() if v is False] == ["lasted_the_schedule"]


@pytest.mark.parametrize("exit_code, finished, stopped, clean", [
    (0, False, True, True), (0, True, False, True), (1, False, True, False), (-9, False, False, False),
    (0, False, False, False)])
def test_the_run_ended_cleanly_only_at_its_budget_or_at_the_soaks_stop_with_code_0(exit_code, finished, stopped,
                                                                                    clean):
    result = _result() | {"learner_exit": exit_code, "finished": finished, "stopped_by_soak": stopped}
    assert checks(result)["ended_cleanly"] is clean


def test_a_start_owes_data_only_with_budget_left_and_is_matched_by_its_own_clock():
    """actor-0 started at 0, 20 and 60 s; its bags' starts at 3 and 62 s (each process's clock, a few
    seconds after the soak's): the start at 20 s sent nothing. With a budget, it is owed data while
    under 90% of the budget is done: at 60 s the budget is spent, so that start owes none. Without
    one, every start is owed."""
    steps_at = lambda s: 1000 * s  # noqa: E731  10,000 env steps by 10 s
    starts, sent = {"actor-0": [0.0, 20.0, 60.0]}, {"actor-0": [3.0, 62.0]}
    assert silent_starts(starts, sent, steps_at, budget=100_000) == [{"actor": "actor-0", "started_s": 20.0}]
    assert silent_starts(starts, sent, steps_at, budget=21_000) == [], "at 20 s, over 90% of 21,000 was done"
    assert silent_starts(starts, {"actor-0": [3.0, 22.0]}, steps_at, budget=100_000) == [
        {"actor": "actor-0", "started_s": 60.0}]
    assert silent_starts(starts, sent, steps_at, budget=None) == [{"actor": "actor-0", "started_s": 20.0}]


def test_a_grown_rss_fails_the_soak():
    result = _result()
    result["growth"] = {"learner": {"rss": {"growth": 0.08}, "fds": {"first": 20, "last": 20},
                                    "threads": {"first": 22, "last": 22}}}
    assert checks(result)["rss_within_5_percent"] is False and checks(result)["fds_and_threads_flat"] is True


@pytest.mark.parametrize("flags, message", [
    (["--minutes", "2", "--learner-at", "500"], "learner-at 500 s is outside the 2-minute schedule"),
    (["--minutes", "0"], "minutes must be > 0"), (["--periods", "5"], "--periods applies to rswa bench bag only")])
def test_a_bad_soak_flag_is_one_line(tmp_path, flags, message):
    done = subprocess.run([sys.executable, "-m", "rswa_tools.cli", "bench", "soak", *flags, "--out",
                           str(tmp_path / "soak")], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and message in done.stderr and "Traceback" not in done.stderr, done.stderr
    assert not (tmp_path / "soak").exists(), "nothing started"


def test_schedule_defaults_put_the_learners_kill_half_way():
    assert Schedule(30).learner_at == 900


@pytest.mark.process
@pytest.mark.slow
def test_a_short_soak_holds_every_transition_once_through_its_faults(ros_env, tmp_path):
    """21 s of faults, counted from the learner's first accepted batch, at 8-18 s: actor-0 SIGKILLed
    and started again, the recorder restarted, actor-1 SIGKILLed and started again, the learner
    SIGKILLed and resumed. No budget: the soak stops the run itself, SETTLE_S after actor-1's restart
    at 16 s, whatever the machine's speed. It ends cleanly; every start sent data; the replay holds
    each transition once, and every bag transition it lacks was lost with the killed learner."""
    from rswa_bench.soak import QUIET_S, SETTLE_S

    out = tmp_path / "soak"
    done = subprocess.run([sys.executable, "-m", "rswa_tools.cli", "bench", "soak", "--json", "--minutes", "0.35",
                           "--actor-every", "8", "--recorder-every", "12", "--learner-at", "18",
                           "--set", "threads=1", "--out", str(out)], env=ros_env, capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, (done.stdout + done.stderr)[-3000:]
    result = json.loads(done.stdout.splitlines()[-1])
    assert result == {k: v for k, v in json.loads((out / SOAK_JSON).read_text()).items() if k != "samples"} | {
        "files": result["files"], "machine": result["machine"]}
    faults = [e["fault"].split()[0] for e in result["events"]]
    assert faults == ["actor-0", "recorder", "actor-1", "learner"], result["events"]
    assert result["checks"] == {"ended_cleanly": True, "lasted_the_schedule": True, "rejoined": True,
                                "accepted_once": True, "rss_within_5_percent": None,
                                "fds_and_threads_flat": None}, result
    assert result["stopped_by_soak"] and not result["finished"]
    actor_1_restart = next(e["s"] for e in result["events"] if e["fault"].startswith("actor-1"))
    assert actor_1_restart + SETTLE_S <= result["ran_s"] <= actor_1_restart + SETTLE_S + QUIET_S + 60, result["ran_s"]
    acc = result["accounting"]
    assert result["starts"] == {a: 1 + faults.count(a) for a in ("actor-0", "actor-1")}
    assert acc["starts_recorded"]["actor-1"] >= 2
    assert acc["replay"] == result["env_steps"] > 0
    assert (out / SOAK_PLOT).stat().st_size > 10_000
