"""What the MAVSDK client scripts share: one JSON line per step, and the connection."""

import asyncio
import contextlib
import json
import time

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk

T0 = time.monotonic()


def report(step, **fields):
    print(json.dumps({"step": step, "t": round(time.monotonic() - T0, 2), **fields}), flush=True)


@contextlib.asynccontextmanager
async def autopilot(port: int):
    """MAVSDK as a ground station on udpin PORT, yielding the first autopilot it finds."""
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as sdk:
        await sdk.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = await sdk.first_autopilot(timeout_s=10.0)
        report("connected", ok=system is not None)
        yield system


async def first(gen, predicate, timeout):
    """The first item of the async generator ``gen`` that ``predicate`` takes, within
    ``timeout`` s."""

    async def run():
        async for x in gen:
            if predicate(x):
                return x

    return await asyncio.wait_for(run(), timeout)
