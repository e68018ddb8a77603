"""MAVSDK in tests: waiting on a subscription."""

from __future__ import annotations

import asyncio
from typing import Any


async def first(gen: Any, cond: Any = lambda x: True, timeout_s: float = 20.0) -> Any:
    """The first item of a MAVSDK subscription that satisfies cond (AssertionError if it ends first)."""

    async def scan() -> Any:
        async for item in gen:
            if cond(item):
                return item
        raise AssertionError("subscription ended")

    try:
        return await asyncio.wait_for(scan(), timeout_s)
    finally:
        await gen.aclose()
