"""The rates both processes must agree on, in one place."""

from __future__ import annotations

ADAPTER_PERIOD_S = 0.02  # the adapter answers one robot state per 20 ms of robot time (50 Hz); one tape step
ROBOT_RATE_HZ = 500.0  # robot states per second of robot time (the 2 ms control tick)
MICROSECONDS_PER_SECOND = 1_000_000
