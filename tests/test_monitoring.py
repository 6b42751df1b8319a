"""The monitor, rswa topic echo/hz and rswa plot against real nodes and real runs."""

from __future__ import annotations

import re
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from rich.console import Console

from helpers import learner_params, small_config, spin_until, start_node, stop, train, wait_for

pytestmark = pytest.mark.process  # real processes over real DDS

HELPERS = Path(__file__).parent / "helpers"


def test_monitor_shows_the_learners_numbers(ros_env, tmp_path, listener):
    from rswa_ros import topics
    from rswa_tools.monitor import MonitorState, render
    from rswa_msgs.msg import ActorStatus, EpisodeReturn, LearnerStats

    node, executor = listener
    state = MonitorState(domain=int(ros_env["ROS_DOMAIN_ID"]))
    console = Console(record=True, width=220)
    console.print(render(state))
    assert f"no learner found on domain {state.domain}" in console.export_text()

    truth = []
    node.create_subscription(LearnerStats, topics.STATS, lambda m: (truth.append(m), state.on_stats(m)),
                             topics.TELEMETRY_QOS)
    node.create_subscription(ActorStatus, topics.ACTOR_STATUS, state.on_status, topics.TELEMETRY_QOS)
    node.create_subscription(EpisodeReturn, topics.EPISODES, state.on_episode, topics.TELEMETRY_QOS)
    learner = start_node("rswa_learner.learner_node", learner_params(tmp_path / "run"), ros_env,
                         tmp_path / "learner.log")
    actor = start_node("rswa_actor.actor_node", ["actor_id:=actor-m"], ros_env, tmp_path / "actor.log")
    try:
        spin_until(executor, lambda: truth and truth[-1].update_step > 100 and "actor-m" in state.actors, 90,
                   "training with one actor")
    finally:
        stop(actor, learner)
    console = Console(record=True, width=220)
    console.print(render(state, now=state.stats_time))
    text = console.export_text()
    last = truth[-1]
    row = next(line for line in text.splitlines() if re.search(rf"\b{last.update_step}\b", line))
    assert str(last.env_steps) in row and f"v{last.policy_version}" in row and str(last.replay_size) in row
    assert f"{last.update_to_data_ratio:.3f}" in row
    assert "actor-m" in text and f"mean {last.td_error_mean:.3g}" in text
    started = time.strftime("%H:%M:%S", time.localtime(state.actors["actor-m"][0].incarnation / 1e9))
    assert re.search(rf"actor-m\s*│\s*{started}", text), "the actor's row says when its process started"
    assert "weights w_k (sorted):" in text


def test_topic_echo_prints_a_real_message(ros_env, tmp_path):
    learner = start_node("rswa_learner.learner_node", learner_params(tmp_path / "run"), ros_env,
                         tmp_path / "learner.log")
    try:
        wait_for(lambda: "run dir" in (tmp_path / "learner.log").read_text(), 60, "the learner to start", learner)
        out = subprocess.run([sys.executable, "-m", "rswa_tools.cli", "topic", "echo", "/rswa/stats", "--once"],
                             env=ros_env, capture_output=True, text=True, timeout=60)
    finally:
        stop(learner)
    assert out.returncode == 0, out.stderr
    msg = yaml.safe_load(out.stdout.split("---")[0])
    assert msg["algorithm"] == "td3" and msg["weighting"] == "rswa" and msg["ensemble_size"] == 3
    assert "stamp" in msg["header"]


def test_topic_hz_measures_a_known_rate(ros_env):
    pub = subprocess.Popen([sys.executable, str(HELPERS / "rate_publisher.py"), "20", "30"], env=ros_env)
    try:
        out = subprocess.run([sys.executable, "-m", "rswa_tools.cli", "topic", "hz", "/rswa/episodes",
                              "--count", "60"], env=ros_env, capture_output=True, text=True, timeout=60)
    finally:
        pub.kill()
    assert out.returncode == 0, out.stderr
    rates = [float(r) for r in re.findall(r"average rate: ([\d.]+)", out.stdout)]
    assert rates and rates[-1] == pytest.approx(20.0, rel=0.15), out.stdout


def test_topic_errors_are_one_line(ros_env):
    out = subprocess.run([sys.executable, "-m", "rswa_tools.cli", "topic", "echo", "/rswa/nothing"],
                         env=ros_env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "not found" in out.stderr and "Traceback" not in out.stderr


def test_plot_two_configs_two_seeds(ros_env, tmp_path):
    runs = []  # local runs: their run directories are a distributed run's (test_trainer.py)
    for weighting in ("rswa", "none"):
        for seed in (0, 1):
            out = tmp_path / f"{weighting}-{seed}"
            train(small_config("td3", weighting, steps=500, seed=seed, eval_every=100, eval_episodes=1), out)
            runs.append(out)
    from rswa_analysis.plot import curves_figure, save
    from rswa_tools.curves import load_all

    fig, groups = curves_figure(load_all(runs))
    ax = fig.axes[0]
    assert ax.get_title() == "InvertedPendulum-v5"
    labels = sorted(line.get_label() for line in ax.get_lines())
    assert labels == ["TD3 (2 seeds)", "TD3+RSWA (2 seeds)"]
    assert len(ax.collections) == 2, "one std band per curve"
    assert all(n == 2 for *_, n in groups.values())
    written = save(fig, str(tmp_path / "fig.png"))
    assert [Path(p).suffix for p in written] == [".png", ".svg"]
    assert Path(written[0]).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and b"<svg" in Path(written[1]).read_bytes()[:500]
    cli = subprocess.run([sys.executable, "-m", "rswa_tools.cli", "plot", *map(str, runs), "-o",
                          str(tmp_path / "cli.png")], env=ros_env, capture_output=True, text=True, timeout=120)
    assert cli.returncode == 0 and "TD3+RSWA" in cli.stdout, cli.stderr
