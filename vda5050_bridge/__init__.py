"""The VDA 5050 processes: the bridge (`antfleet vda5050-bridge`) and a simulated AGV.

`link` is one robot's side of the bridge and `agv` the simulated AGV, both pure (time
passed in); `service` and `agv_service` are their shells; `mqtt` is the paho-mqtt seam.
The mappings themselves are `vda5050`'s; this package owns the I/O.
"""

from vda5050_bridge.errors import BadBrokerUrl, BridgeError, BrokerUnreachable, RouterUnreachable

__all__ = ["BadBrokerUrl", "BridgeError", "BrokerUnreachable", "RouterUnreachable"]
