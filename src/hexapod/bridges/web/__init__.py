"""Drive it from a phone: `hexapod run --web [HOST:]PORT` serves one page and a WebSocket.

`WebBridge(config, "127.0.0.1:8080")` is one of the daemon's bridges:
`start(hub, teleop)` listens and prints the page's address with its token,
`close()` stops. The page (static/) has a touch joystick with the gamepad's
mapping, a spin slider, stand/sit, the gait and pose controls the robot
offers, a large STOP and a 10 Hz status; the protocol and its safety rules
are in `protocol.py`, the server in `server.py` (aiohttp, imported only
when the bridge starts).
"""

from hexapod.bridges.web.bridge import DEFAULT_BIND, DEFAULT_PORT, WebBridge
from hexapod.bridges.web.protocol import Capabilities, ProtocolError, WebOperators, parse_message

__all__ = ["DEFAULT_BIND", "DEFAULT_PORT", "Capabilities", "ProtocolError", "WebBridge", "WebOperators",
           "parse_message"]
