"""Choose the LCM URL and check that UDP multicast works on this host.

The URL comes from, in order: the command line (``--lcm-url``), the ``lcm_url`` of the link profile
given with ``--config``, the ``LCM_DEFAULT_URL`` environment variable (the same variable the LCM
library reads), and finally ``DEFAULT_LCM_URL``, whose ``ttl=0`` keeps every packet on this host.
What the user names for this run wins over what the shell happens to hold: a ``--config`` file
outranks the environment, and a process says in one line when it set an ``$LCM_DEFAULT_URL``
aside (``overridden_environment_note``). A real robot is reached by passing its network's URL
explicitly; nothing here ever raises the TTL on its own.

The multicast self-test publishes on the URL's group, interface options and TTL but on a port of
its own (``SELF_TEST_PORT``), so its ``LCM_SELF_TEST_*`` messages never reach the run's
subscribers, its lcm-logger logs or its spy tables. Multicast routing and loopback are per group
and interface, not per port, so the test answers the same question.
"""

from __future__ import annotations

import argparse
import os
import random
import secrets
import sys
import time
import urllib.parse
from collections.abc import Mapping

import lcm

DEFAULT_LCM_URL = "udpm://239.255.76.67:7667?ttl=0"
LCM_URL_ENVIRONMENT_VARIABLE = "LCM_DEFAULT_URL"
MULTICAST_FIX = "sudo ip link set lo multicast on; sudo ip route replace 224.0.0.0/4 dev lo"
SELF_TEST_CHANNEL_PREFIX = "LCM_SELF_TEST_"
SELF_TEST_RESEND_S = 0.2
LCM_DEFAULT_GROUP = "239.255.76.67"  # what LCM uses for a udpm:// URL without an address
SELF_TEST_PORT = 7661  # no project URL uses it; the port below it when a URL does


PRIVATE_PORT_LOW = 10_000  # lowest port a private run's URL takes
EPHEMERAL_PORT_RANGE = "/proc/sys/net/ipv4/ip_local_port_range"
PRECEDENCE = "--lcm-url, then --config's lcm_url, then $LCM_DEFAULT_URL, then the ttl=0 default"


def _candidates(explicit: str | None, config_url: str | None,
                environ: Mapping[str, str] | None) -> list[tuple[str, str | None]]:
    """(source, URL) in the order of precedence, the default last."""
    environ = os.environ if environ is None else environ
    return [("--lcm-url", explicit), ("--config", config_url),
            (f"${LCM_URL_ENVIRONMENT_VARIABLE}", environ.get(LCM_URL_ENVIRONMENT_VARIABLE)),
            ("the default", DEFAULT_LCM_URL)]


def resolve_lcm_url_source(explicit: str | None = None, config_url: str | None = None,
                           environ: Mapping[str, str] | None = None) -> tuple[str, str]:
    """(URL, where it came from): --lcm-url, then --config, then $LCM_DEFAULT_URL, then the default."""
    return next((url, source) for source, url in _candidates(explicit, config_url, environ) if url)


def resolve_lcm_url(explicit: str | None = None, config_url: str | None = None,
                    environ: Mapping[str, str] | None = None) -> str:
    """The LCM URL to use: explicit, then config, then $LCM_DEFAULT_URL, then the ttl=0 default."""
    return resolve_lcm_url_source(explicit, config_url, environ)[0]


def overridden_environment_note(explicit: str | None = None, config_url: str | None = None,
                                environ: Mapping[str, str] | None = None) -> str | None:
    """One line when $LCM_DEFAULT_URL is set to another URL than the one used, else None."""
    environ = os.environ if environ is None else environ
    set_url = environ.get(LCM_URL_ENVIRONMENT_VARIABLE)
    url, source = resolve_lcm_url_source(explicit, config_url, environ)
    if not set_url or set_url == url:
        return None
    return (f"LCM URL {url} from {source}; ${LCM_URL_ENVIRONMENT_VARIABLE}={set_url} is set aside "
            f"(precedence: {PRECEDENCE})")


def resolve_lcm_url_saying(explicit: str | None, config_url: str | None, tool: str) -> str:
    """``resolve_lcm_url``, first printing ``overridden_environment_note``'s line (prefixed with ``tool``) if any."""
    note = overridden_environment_note(explicit, config_url)
    if note is not None:
        print(f"{tool}: {note}", flush=True)
    return resolve_lcm_url(explicit, config_url)


def url_ttl(url: str) -> int | None:
    """The ``ttl`` query value of a ``udpm://`` URL (LCM's default is 0), or None for other schemes."""
    parsed = urllib.parse.urlparse(url)
    if parsed.scheme != "udpm":
        return None
    values = urllib.parse.parse_qs(parsed.query).get("ttl", ["0"])
    return int(values[-1])


def add_lcm_url_argument(parser: argparse.ArgumentParser) -> None:
    """Add the shared ``--lcm-url`` option to a tool's argument parser."""
    parser.add_argument(
        "--lcm-url",
        default=None,
        help=f"LCM URL (default: the --config profile's lcm_url where the tool takes --config, else "
             f"${LCM_URL_ENVIRONMENT_VARIABLE}, else {DEFAULT_LCM_URL})",
    )


def _ephemeral_port_low() -> int:
    """The kernel's first ephemeral port (32768 where it cannot be read)."""
    try:
        with open(EPHEMERAL_PORT_RANGE, encoding="ascii") as ranges:
            return int(ranges.read().split()[0])
    except (OSError, ValueError, IndexError):
        return 32_768


def private_udpm_url() -> str:
    """A ``ttl=0`` udpm URL on a random even port of its own (the odd port above it is free too).

    The port lies below the kernel's ephemeral range: every LCM handle's send socket holds an
    ephemeral UDP port, and a multicast bind on a port such a socket holds fails with "Address
    already in use" (the socket has no SO_REUSEADDR), which a port drawn from the whole range hit
    now and then when many runs shared the host. The odd port is for the link emulator's adapter
    side (``link_emulator.adapter_side_url``).
    """
    high = max(PRIVATE_PORT_LOW + 2, _ephemeral_port_low() - 2)
    port = random.SystemRandom().randrange(PRIVATE_PORT_LOW, high, 2)
    return f"udpm://{LCM_DEFAULT_GROUP}:{port}?ttl=0"


def self_test_url(url: str) -> str:
    """``url`` (a ``udpm://`` URL) with its port replaced by the self-test's own port."""
    parsed = urllib.parse.urlparse(url)
    port = SELF_TEST_PORT if parsed.port != SELF_TEST_PORT else SELF_TEST_PORT - 1
    return parsed._replace(netloc=f"{parsed.hostname or LCM_DEFAULT_GROUP}:{port}").geturl()


def multicast_self_test(url: str, timeout_s: float = 1.0) -> tuple[bool, str]:
    """Publish on a private channel and wait for the echo; ``(ok, one-line message)``.

    The echo travels on ``self_test_url(url)``: the same group and options, the self-test's port."""
    scheme = urllib.parse.urlparse(url).scheme
    if scheme == "memq":
        return True, "memq:// is in-process; no multicast needed"
    if scheme != "udpm":
        return True, f"{scheme}:// is not UDP multicast; self-test not applicable"
    failure = f"LCM multicast self-test failed on {url}: {{}}; to fix, run: {MULTICAST_FIX}"
    try:
        lcm_handle = lcm.LCM(self_test_url(url))
    except (RuntimeError, OSError) as error:
        return False, failure.format(f"cannot open it ({error}; check the address too)")
    channel = f"{SELF_TEST_CHANNEL_PREFIX}{os.getpid()}_{secrets.token_hex(4)}"
    token = secrets.token_bytes(16)
    received: list[bytes] = []
    subscription = lcm_handle.subscribe(channel, lambda _channel, data: received.append(data))
    try:
        if _wait_for_echo(lcm_handle, channel, token, received, timeout_s):
            return True, f"LCM multicast works on {url}"
        return False, failure.format(f"own message not received within {timeout_s:g} s")
    except OSError as error:
        return False, failure.format(f"publish failed ({error})")
    finally:
        lcm_handle.unsubscribe(subscription)


def _wait_for_echo(lcm_handle: lcm.LCM, channel: str, token: bytes, received: list[bytes], timeout_s: float) -> bool:
    """Publish ``token`` every SELF_TEST_RESEND_S until it comes back or ``timeout_s`` passes."""
    deadline = time.monotonic() + timeout_s
    next_send = time.monotonic()
    while token not in received:
        now = time.monotonic()
        if now >= deadline:
            return False
        if now >= next_send:
            lcm_handle.publish(channel, token)
            next_send = now + SELF_TEST_RESEND_S
        wait_s = min(deadline, next_send) - now
        lcm_handle.handle_timeout(max(1, int(wait_s * 1000)))
    return True


def run(*, lcm_url: str, timeout_s: float) -> int:
    """Print the resolved URL and the self-test result; 0 when multicast works."""
    ok, message = multicast_self_test(lcm_url, timeout_s)
    print(message)
    return 0 if ok else 1


def main(argv: list[str] | None = None) -> int:
    """Parse arguments and run the LCM self-test."""
    parser = argparse.ArgumentParser(description="Check that LCM messages come back on this host.")
    add_lcm_url_argument(parser)
    parser.add_argument("--timeout", type=float, default=1.0, help="seconds to wait for the echo")
    args = parser.parse_args(argv)
    return run(lcm_url=resolve_lcm_url(args.lcm_url), timeout_s=args.timeout)


if __name__ == "__main__":
    sys.exit(main())
