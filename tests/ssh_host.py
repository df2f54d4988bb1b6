"""An SSH host on this machine for the SSH cluster test: ``python ssh_host.py HOST_KEY AUTHORIZED_KEYS``.

It speaks the real SSH protocol (asyncssh's server, the library Dask's SSHCluster connects with),
accepts only the authorised client key, and runs each command in a shell as sshd does, so the
cluster is started exactly as on a set of hosts.  It prints its port, then serves until killed.
"""

from __future__ import annotations

import asyncio
import contextlib
import subprocess
import sys

import asyncssh


async def run_command(process: asyncssh.SSHServerProcess) -> None:
    """The command's output is copied to the end before its exit status is sent: asyncssh's own
    redirect can still be writing when the child exits, and a write to the closed channel drops
    the whole connection (the next command on it then fails with "SSH connection closed")."""
    child = await asyncio.create_subprocess_shell(process.command, stdin=subprocess.PIPE,
                                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    await process.redirect(stdin=child.stdin)
    await asyncio.gather(_copy(child.stdout, process.stdout), _copy(child.stderr, process.stderr))
    process.exit(await child.wait())


async def _copy(source: asyncio.StreamReader, sink: asyncssh.SSHWriter) -> None:
    while chunk := await source.read(1 << 16):
        with contextlib.suppress(BrokenPipeError):  # the client has gone: read on, so the command never blocks
            sink.write(chunk)


async def serve(host_key: str, authorized_keys: str) -> None:
    server = await asyncssh.listen("127.0.0.1", 0, server_host_keys=[host_key],
                                   authorized_client_keys=authorized_keys, process_factory=run_command,
                                   encoding=None)
    print(server.sockets[0].getsockname()[1], flush=True)
    await server.wait_closed()


if __name__ == "__main__":
    asyncio.run(serve(*sys.argv[1:3]))
