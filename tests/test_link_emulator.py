"""The link emulator in one process over memq:// (each memq handle is its own bus and, like a udpm
socket, hears its own publications), its fault file loader, and its command line over ttl=0."""

from __future__ import annotations

import pathlib
import time

import lcm
import numpy as np
import pytest

from lcm_process_support import REPO_ROOT, private_url, process_group, require_multicast
from common.link_profile import load_profile
from common.typed_config import ConfigError
from tools.operate.link_emulator import LinkEmulator, adapter_side_url, check_local, parse_summary
from tools.operate.link_faults import ADAPTER_TO_ROBOT, ROBOT_TO_ADAPTER, LinkFaults, load_link_faults, uniform_faults
from tools.operate.process_group import python_module, wait_for_line

FAULT_FILES = sorted((REPO_ROOT / "config" / "link_faults").glob("*.yaml"))
SERVE_WAIT_S = 0.0005  # the test publishes from the emulator's own thread, so it must not sleep long
DELAY_TOLERANCE_MS = 2.0  # the emulator aims well under 1 ms (bench_link prints it); a loaded host adds its own


def _relay(config, messages: int, spacing_s: float = 0.0005, channel: str = "adapter_state"):
    """Publish ``messages`` numbered payloads on the robot side; return (arrivals, emulator, send times)."""
    robot, adapter = lcm.LCM("memq://"), lcm.LCM("memq://")
    emulator = LinkEmulator(robot, adapter, LinkFaults(config))
    arrivals: list[tuple[float, int]] = []
    adapter.subscribe(channel, lambda _c, data: arrivals.append((time.monotonic(), int.from_bytes(data, "big"))))
    sent = []
    for number in range(messages):
        sent.append(time.monotonic())
        robot.publish(channel, number.to_bytes(4, "big"))
        end = time.monotonic() + spacing_s
        while time.monotonic() < end:
            emulator.serve_once(SERVE_WAIT_S)
    end = time.monotonic() + 0.2
    while time.monotonic() < end:
        emulator.serve_once(SERVE_WAIT_S)
    return arrivals, emulator, sent


@pytest.mark.parametrize("path", FAULT_FILES, ids=lambda p: p.name)
def test_shipped_fault_files_load(path: pathlib.Path) -> None:
    config = load_link_faults(path)
    assert set(config.directions) == {ROBOT_TO_ADAPTER, ADAPTER_TO_ROBOT}


def test_unknown_keys_and_bad_values_name_the_file(tmp_path: pathlib.Path) -> None:
    cases = {"top.yaml": "robot_to_adaptr: {}\n", "inner.yaml": "robot_to_adapter: {default: {drop: 0.1}}\n",
             "range.yaml": "adapter_to_robot: {default: {drop_probability: 1.5}}\n",
             "channel.yaml": "adapter_to_robot: {channels: {adapter_tape: {delay: 3}}}\n"}
    for name, text in cases.items():
        path = tmp_path / name
        path.write_text(text)
        with pytest.raises(ConfigError, match=name):
            load_link_faults(path)


def test_channel_override_keeps_the_other_default_keys(tmp_path: pathlib.Path) -> None:
    path = tmp_path / "faults.yaml"
    path.write_text("adapter_to_robot:\n  default: {drop_probability: 0.2, delay_ms: 40}\n"
                    "  channels: {adapter_status: {delay_ms: 0}}\n")
    direction = load_link_faults(path).directions[ADAPTER_TO_ROBOT]
    status, tape = direction.for_channel("adapter_status"), direction.for_channel("adapter_tape")
    assert (status.drop_probability, status.delay_ms) == (0.2, 0.0) and tape.delay_ms == 40.0


def test_decisions_are_seeded_and_drop_at_the_configured_rate() -> None:
    first, second = LinkFaults(uniform_faults(0.2, seed=4)), LinkFaults(uniform_faults(0.2, seed=4))
    fates = [first.fate(ROBOT_TO_ADAPTER, "x") for _ in range(20_000)]
    assert fates == [second.fate(ROBOT_TO_ADAPTER, "x") for _ in range(20_000)]
    assert abs(np.mean([not fate.delays_s for fate in fates]) - 0.2) < 0.01


def test_every_message_crosses_once_with_the_delay_and_nothing_comes_back() -> None:
    """Zero loss, 5 ms: each message arrives exactly once, 5 ms later to well under 1 ms; no echo loop."""
    arrivals, emulator, sent = _relay(uniform_faults(0.0, 5.0), 200)
    assert [number for _, number in arrivals] == list(range(200))
    delays_ms = np.array([(arrived - sent[number]) * 1000.0 for arrived, number in arrivals])
    assert np.median(np.abs(delays_ms - 5.0)) < DELAY_TOLERANCE_MS / 2 and np.min(delays_ms) >= 5.0
    assert emulator.summary()["release_lateness_ms_p50"] < DELAY_TOLERANCE_MS / 4
    counts = emulator.summary()["counts"]
    assert counts[ROBOT_TO_ADAPTER]["adapter_state"]["relayed"] == 200
    assert counts[ADAPTER_TO_ROBOT] == {}  # the relayed copies heard on the adapter side were not sent back
    assert emulator.summary()["own_echoes_ignored"] == 200


def test_drops_duplicates_and_reordering_are_counted_as_they_happened(tmp_path: pathlib.Path) -> None:
    path = tmp_path / "faults.yaml"
    path.write_text("seed: 3\nrobot_to_adapter:\n  default: {drop_probability: 0.1, duplicate_probability: 0.1,"
                    " reorder_probability: 0.1, reorder_extra_ms: 3.0}\n")
    arrivals, emulator, _ = _relay(load_link_faults(path), 600)
    counts = emulator.summary()["counts"][ROBOT_TO_ADAPTER]["adapter_state"]
    numbers = [number for _, number in arrivals]
    assert counts["received"] == 600 and counts["relayed"] == len(numbers)
    assert counts["relayed"] == 600 + counts["duplicated"] - counts["dropped"]
    missing, repeats = 600 - len(set(numbers)), len(numbers) - len(set(numbers))
    assert missing <= counts["dropped"] and repeats <= counts["duplicated"]  # nothing lost or repeated unaccounted
    assert set(numbers) <= set(range(600))
    overtaken = sum(1 for i, n in enumerate(numbers) if n < max(numbers[:i], default=-1))
    assert counts["reordered"] == overtaken > 0 and counts["duplicated"] > 0 and counts["dropped"] > 0


def test_urls_must_stay_on_this_host() -> None:
    check_local("udpm://239.255.76.67:7667?ttl=0")
    check_local("memq://")
    real_robot = load_profile(REPO_ROOT / "config" / "real_robot.yaml").lcm_url  # parsed, never opened
    for url in (real_robot, "udp://127.0.0.1:7667"):
        with pytest.raises(ValueError, match="ttl=0"):
            check_local(url)
    assert adapter_side_url("udpm://239.255.76.67:7667?ttl=0") == "udpm://239.255.76.67:7668?ttl=0"


def test_command_line_relays_and_prints_its_summary() -> None:
    url = private_url()
    require_multicast(url)
    other = adapter_side_url(url)
    with process_group() as group:
        child = group.start("link", python_module("tools.operate.link_emulator", "--robot-url", url, "--adapter-url", other,
                                                  "--config", str(REPO_ROOT / "config/link_faults/delay40.yaml")))
        assert wait_for_line(child, "relaying", 30.0), child.output
        robot, adapter = lcm.LCM(url), lcm.LCM(other)
        heard = []
        adapter.subscribe("operator_command", lambda _c, data: heard.append(data))
        for _ in range(5):
            robot.publish("operator_command", b"hello")
            time.sleep(0.02)
        end = time.monotonic() + 1.0
        while time.monotonic() < end and len(heard) < 5:
            adapter.handle_timeout(50)
        code = child.stop()
    summary = parse_summary(child.output)
    assert code == 0 and summary is not None, child.output
    assert summary["counts"][ROBOT_TO_ADAPTER]["operator_command"]["relayed"] == 5 == len(heard)
