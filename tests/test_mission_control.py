"""The runner's control client on real TCP: a simulator that stops answering costs a bounded wait, and a
late reply can never be taken for the answer to a later request."""

import asyncio
import time

import pytest

from flock_mav.mission.control import AsyncSimControl, ControlError


async def _serve(handler):
    server = await asyncio.start_server(handler, "127.0.0.1", 0)
    return server, server.sockets[0].getsockname()[1]


def test_a_silent_simulator_costs_one_timeout_and_closes_the_connection():
    async def main():
        async def silent(reader, writer):
            await reader.readline()
            await asyncio.sleep(30)

        server, port = await _serve(silent)
        async with server:
            control = await AsyncSimControl.connect(port)
            t0 = time.monotonic()
            with pytest.raises(ControlError, match="did not answer within 0.2 s"):
                await control.request("status", timeout_s=0.2)
            assert time.monotonic() - t0 < 2.0
            with pytest.raises(ControlError, match="connection closed"):  # its reply may still come: never read
                await control.request("status")
            control.close()

    asyncio.run(main())


def test_a_cancelled_request_closes_the_connection_too():
    async def main():
        async def slow(reader, writer):
            await reader.readline()
            await asyncio.sleep(0.3)
            writer.write(b'{"ok": true, "t_s": 1}\n')
            await writer.drain()
            await reader.readline()
            writer.write(b'{"ok": true, "t_s": 2}\n')
            await writer.drain()

        server, port = await _serve(slow)
        async with server:
            control = await AsyncSimControl.connect(port)
            task = asyncio.ensure_future(control.request("status"))
            await asyncio.sleep(0.05)
            task.cancel()
            with pytest.raises(asyncio.CancelledError):
                await task
            with pytest.raises(ControlError, match="cancelled"):
                await control.request("status")

    asyncio.run(main())


def test_replies_refused_or_not_json_are_control_errors():
    async def main():
        replies = iter([b'{"ok": true, "t_s": 3.5}\n', b'{"ok": false, "error": "no such vehicle"}\n',
                        b"[[[[\n", b"[" * 100_000 + b"\n"])

        async def scripted(reader, writer):
            while await reader.readline():
                writer.write(next(replies))
                await writer.drain()

        server, port = await _serve(scripted)
        async with server:
            control = await AsyncSimControl.connect(port)
            assert (await control.request("status"))["t_s"] == 3.5
            with pytest.raises(ControlError, match="no such vehicle"):
                await control.request("crash", vehicle=9)
            for _ in range(2):
                with pytest.raises(ControlError, match="not JSON"):
                    await control.request("status")
            control.close()

    asyncio.run(main())


def test_a_closed_port_is_a_control_error():
    async def main():
        server, port = await _serve(lambda r, w: None)
        server.close()
        await server.wait_closed()
        with pytest.raises(ControlError, match=f"port {port}"):
            await AsyncSimControl.connect(port, timeout_s=1.0)

    asyncio.run(main())
