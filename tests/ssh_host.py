"""An SSH host on this machine for the SSH cluster test: ``python ssh_host.py HOST_KEY AUTHORIZED_KEYS``.

It speaks the real SSH protocol (asyncssh's server, the library Dask's SSHCluster connects with),
accepts only the authorised client key, and runs each command in a shell as sshd does, so the
cluster is started exactly as on a set of hosts.  It prints its port, then serves until killed.
"""

from __future__ import annotations

import asyncio
import subprocess
import sys

import asyncssh


async def run_command(process: asyncssh.SSHServerProcess) -> None:
    child = await asyncio.create_subprocess_shell(process.command, stdin=subprocess.PIPE,
                                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    await process.redirect(stdin=child.stdin, stdout=child.stdout, stderr=child.stderr)
    process.exit(await child.wait())


async def serve(host_key: str, authorized_keys: str) -> None:
    server = await asyncssh.listen("127.0.0.1", 0, server_host_keys=[host_key],
                                   authorized_client_keys=authorized_keys, process_factory=run_command)
    print(server.sockets[0].getsockname()[1], flush=True)
    await server.wait_closed()


if __name__ == "__main__":
    asyncio.run(serve(*sys.argv[1:3]))
