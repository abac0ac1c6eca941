"""Where the viewer is reached (light: no rerun import), for the bridge and `swarm up`."""
from __future__ import annotations

from urllib.parse import quote

GRPC_PORT = 9876  # the viewer's Rerun Relay (spawned viewer or web server), on 127.0.0.1
# what the SDK and viewers connect to: Rerun 0.47 names the path `/relay` (`/proxy`, the name
# up to 0.41, is still accepted as an alias)
GRPC_URL = f"rerun+http://127.0.0.1:{GRPC_PORT}/relay"


def web_url(web_port: int) -> str:
    """The one address that opens the live run in a browser (`--viewer web`): the web
    viewer's page told where the run's stream is."""
    return f"http://127.0.0.1:{web_port}/?url={quote(GRPC_URL, safe='')}"
