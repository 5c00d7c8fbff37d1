"""Message loss and delay on one link (fault injection; pure core, no rclpy).

Problem: show that the sim-controller loop degrades gracefully when messages are lost or
late. A :class:`FaultInjector` sits on one direction of a link: each offered message is
dropped with probability ``drop``, else held for ``d`` control ticks, d drawn uniformly
from ``[delay_min, delay_max]`` (d = 0: passed on at once). Random draws come from a
generator seeded by (``seed``, ``stream``), so a run is reproducible from its spec and
the order of offers. Messages may come out reordered, as they would on a real network.
"""

from __future__ import annotations

import heapq
import itertools
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from msg_defs.errors import ConfigError, check_range

MAX_DROP = 0.9
"""Above this the link is dead, not lossy; kill the process instead."""
MAX_DELAY_TICKS = 100
DUE_TOLERANCE_S = 1e-9
"""A message due at ``now`` within this is due (floating-point sums of tick lengths)."""


@dataclass(frozen=True)
class FaultSpec:
    """Loss probability (0..MAX_DROP), delay range in control ticks, seed."""

    drop: float = 0.0
    delay_min: int = 0
    delay_max: int = 0
    seed: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "drop", check_range("drop", self.drop, 0.0, MAX_DROP))
        for name in ("delay_min", "delay_max", "seed"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ConfigError(f"{name}={value!r} must be an integer >= 0")
        if not self.delay_min <= self.delay_max <= MAX_DELAY_TICKS:
            raise ConfigError(f"delay range [{self.delay_min}, {self.delay_max}] ticks must satisfy "
                              f"0 <= delay_min <= delay_max <= {MAX_DELAY_TICKS}")


@dataclass
class LinkStats:
    offered: int = 0
    dropped: int = 0
    delivered: int = 0
    delay_ticks: int = 0
    """Sum of the delays drawn for passed messages (ticks)."""

    def as_dict(self) -> dict[str, int]:
        return {"offered": self.offered, "dropped": self.dropped, "delivered": self.delivered,
                "delay_ticks": self.delay_ticks}


@dataclass
class FaultInjector:
    """One lossy, delaying direction of a link; time ``now`` is given by the caller (s)."""

    spec: FaultSpec
    period: float
    """Length of one control tick (s)."""
    stream: int = 0
    stats: LinkStats = field(default_factory=LinkStats)

    def __post_init__(self) -> None:
        check_range("period", self.period, 0.0, low_open=True)
        self._rng = np.random.default_rng([self.spec.seed, self.stream])
        self._queue: list[tuple[float, int, Any]] = []
        self._seq = itertools.count()

    def offer(self, item: Any, now: float) -> list[Any]:
        """Take one message; returns what is to be delivered now (it, if undelayed, and any due)."""
        self.stats.offered += 1
        if self._rng.random() < self.spec.drop:
            self.stats.dropped += 1
            return self.due(now)
        delay = int(self._rng.integers(self.spec.delay_min, self.spec.delay_max + 1))
        self.stats.delay_ticks += delay
        heapq.heappush(self._queue, (now + delay * self.period, next(self._seq), item))
        return self.due(now)

    def due(self, now: float) -> list[Any]:
        """Messages whose delay has passed, in the order they fall due."""
        out = []
        while self._queue and self._queue[0][0] <= now + DUE_TOLERANCE_S:
            out.append(heapq.heappop(self._queue)[2])
        self.stats.delivered += len(out)
        return out

    @property
    def pending(self) -> int:
        return len(self._queue)
