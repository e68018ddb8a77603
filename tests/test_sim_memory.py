"""The simulator's memory stays flat over a long run (nothing kept per frame)."""

from __future__ import annotations

import subprocess
import sys
import textwrap

STEPS = 100_000
"""About half an hour of sim time at the default control rate."""
MAX_GROWTH_KB = 3 * 1024
"""A byte or two per step would stay below this; one pymunk Buffer per step (the bug) is about 15 MB."""

# In a process of its own: in the test process, memory that earlier tests freed is reused and hides growth.
MEASURE = textwrap.dedent(f"""
    from pathlib import Path
    import numpy as np
    from sim_vehicle.config import world_from_mapping
    from sim_vehicle.physics import PymunkBackend
    from sim_vehicle.state import FleetState

    def rss_kb():
        line = next(x for x in Path("/proc/self/status").read_text().splitlines() if x.startswith("VmRSS:"))
        return int(line.split()[1])

    cfg = world_from_mapping({{}}, count=7, base_port=0)
    fleet = FleetState(7, cfg.start_positions())
    backend = PymunkBackend(fleet.home_ne, cfg.vehicle, cfg.obstacles)
    forces = np.zeros((7, 2))
    for _ in range(1000):  # warm up allocators and caches
        backend.step(forces, 0.001, 1)
    before = rss_kb()
    for _ in range({STEPS}):
        backend.step(forces, 0.001, 1)
    print(rss_kb() - before)
""")


def test_pymunk_steps_keep_memory_flat():
    p = subprocess.run([sys.executable, "-c", MEASURE], capture_output=True, text=True, timeout=240, check=True)
    growth = int(p.stdout.strip())
    assert growth < MAX_GROWTH_KB, f"RSS grew {growth} kB over {STEPS} physics steps"
