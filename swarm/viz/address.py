"""Where the viewer is reached (light: no rerun import), for the bridge and `swarm up`."""
from __future__ import annotations

GRPC_PORT = 9876  # the viewer's gRPC proxy (spawned viewer or web server), on 127.0.0.1


def web_url(web_port: int) -> str:
    """The one address that opens the live run in a browser (`--viewer web`): the web
    viewer's page told where the run's stream is."""
    return (f"http://127.0.0.1:{web_port}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{GRPC_PORT}"
            f"%2Fproxy")
