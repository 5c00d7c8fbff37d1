"""Soak: minutes of simulated time, composed (sim + controller + recorder, one process).

The controller sways the body (2 cm, 2 s period) the whole time, so every joint keeps
moving; the recorder takes every topic. Checked: no missed or rejected tick in lockstep
(the stated rate: 0), the bag holds exactly as many robot states as the sim published,
and the process's resident memory grows by less than ``MAX_RSS_GROWTH_MB`` between 10 %
of the run and its end (reported). ``LDOG_SOAK_SECONDS`` (sim time, default 600 = the
issue's 10 minutes) sets the length; marker ``soak``: not in ``make test``.
"""

from __future__ import annotations

import os
import time

import pytest

from ldog_tools.faults.fault_report import record_row
from msg_defs import contract

SOAK_SECONDS = float(os.environ.get("LDOG_SOAK_SECONDS", "600"))
WALL_PER_SIM = 8.0
"""Timeout allowance: wall seconds per simulated second (measured 3.0: a 120 s soak took 361 s on 2 loaded cores)."""
pytestmark = [pytest.mark.soak, pytest.mark.reliability, pytest.mark.slow,
              pytest.mark.timeout(max(600, round(WALL_PER_SIM * SOAK_SECONDS)))]
MAX_RSS_GROWTH_MB = 50.0
"""Generous: the recorder's counters and the executor must not grow with the run; a leak of even
100 bytes per tick would show as 30 MB over 10 minutes."""
MAX_MISSED_RATE = 0.0
SWAY = {"sway_amplitude": 0.02, "sway_period": 2.0}


def _rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def test_soak_composed_with_the_recorder(tmp_path):
    import rclpy
    from rclpy.context import Context
    from rclpy.experimental import EventsExecutor
    from rclpy.parameter import Parameter

    from ldog_control.node import ControllerNode
    from ldog_sim.node import SimNode
    from ldog_tools.bringup.processes import private_domain_id
    from ldog_tools.bringup.walk import expected_topics
    from ldog_tools.recording.bag import BagReader
    from ldog_tools.recording.record import Recorder, RecordOptions

    ctx = Context()
    rclpy.init(context=ctx, domain_id=private_domain_id())
    executor = EventsExecutor(context=ctx)
    rec_node = rclpy.create_node("ldog_record", context=ctx)
    recorder = Recorder(rec_node, RecordOptions(out=tmp_path / "bag", expect=expected_topics()))
    sim = SimNode(context=ctx, parameter_overrides=[Parameter("duration", value=SOAK_SECONDS)])
    ctrl = ControllerNode(context=ctx, parameter_overrides=[Parameter(k, value=v) for k, v in SWAY.items()])
    nodes = [rec_node, sim, ctrl]
    for node in nodes:
        executor.add_node(node)
    rss_early, wall0 = None, time.monotonic()
    try:
        while not sim.done:
            executor.spin_once(timeout_sec=0.1)
            if rss_early is None and sim.state.t >= 0.1 * SOAK_SECONDS:
                rss_early = _rss_mb()
        for _ in range(20):  # let the recorder take the last messages
            executor.spin_once(timeout_sec=0.05)
        rss_end = _rss_mb()
        wall = time.monotonic() - wall0
        stats = recorder.close()
    finally:
        for node in nodes:
            executor.remove_node(node)
        sim.close()
        for node in nodes:
            node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown(context=ctx)
    reader = BagReader(tmp_path / "bag")
    in_bag = reader.topics[contract.TOPICS.robot_state].count
    ticks = sim.state.tick
    growth = rss_end - rss_early
    print(f"soak {SOAK_SECONDS:.0f} s sim in {wall:.0f} s wall ({ticks / wall:.0f} ticks/s): missed {sim.missed}, "
          f"rejected {sim.rejected}; robot states published {sim.states_published}, in the bag {in_bag}; "
          f"recorder dropped {sum(stats.dropped.values())}; RSS {rss_early:.1f} -> {rss_end:.1f} MB "
          f"(+{growth:.1f} MB); body z {sim.state.truth_q[2]:.3f} m")
    assert sim.missed <= MAX_MISSED_RATE * ticks and sim.rejected == 0
    assert not reader.truncated and in_bag == sim.states_published
    assert growth < MAX_RSS_GROWTH_MB
    assert not sim.state.fallen
    record_row(f"soak {SOAK_SECONDS:.0f} s composed + recorder", 1, 1, sim.states_published - in_bag,
               f"RSS +{growth:.1f} MB, missed {sim.missed}, {ticks / wall:.0f} ticks/s")
