"""What MAVSDK does against the simulator through one ground-station port (`sim-vehicle --out`).

`python benchmarks/interop_probe.py` starts `sim-vehicle --count 3 --out udp:127.0.0.1:PORT`, listens
there with MAVSDK (`udpin://`), and prints one line per step: every system discovered, then arm,
takeoff and land of each vehicle through that one connection (docs/interop.md has the figures).
"""

from __future__ import annotations

import asyncio
import socket
import time
from pathlib import Path
from tempfile import TemporaryDirectory

from sim_vehicle.testing import SimProcess

N = 3


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


async def probe(port: int) -> None:
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

    async with Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as m:
        await m.add_any_connection(f"udpin://127.0.0.1:{port}")
        t0 = time.monotonic()
        found: dict[int, object] = {}
        while len(found) < N and time.monotonic() - t0 < 15:
            for system in await m.get_systems():
                sid = await system.get_system_id()
                if sid not in found and await system.has_autopilot():
                    found[sid] = system
            await asyncio.sleep(0.2)
        print(f"MAVSDK udpin on one port: systems {sorted(found)} discovered in {time.monotonic() - t0:.1f} s")
        for sid, system in sorted(found.items()):
            act, tel = ActionAsync(system), TelemetryAsync(system)
            results = []
            for name, step in (("set_takeoff_altitude(5)", act.set_takeoff_altitude(5.0)), ("arm", act.arm()),
                               ("takeoff", act.takeoff())):
                try:
                    await step
                    results.append(f"{name} ok")
                except Exception as exc:  # the probe reports what MAVSDK said
                    results.append(f"{name} {type(exc).__name__}: {exc}")
            await asyncio.sleep(3)
            pos = await tel.position()
            try:
                await act.land()
                results.append("land ok")
            except Exception as exc:
                results.append(f"land {type(exc).__name__}: {exc}")
            print(f"  sysid {sid}: " + ", ".join(results) + f"; relative altitude {pos.relative_altitude_m:.1f} m")


def main() -> None:
    port = _free_port()
    with TemporaryDirectory() as tmp, SimProcess(["--count", str(N), "--speedup", "2", "--out",
                                                  f"udp:127.0.0.1:{port}"], Path(tmp)):
        asyncio.run(probe(port))


if __name__ == "__main__":
    main()
