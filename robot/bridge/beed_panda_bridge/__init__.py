"""beed-panda-bridge: the gRPC bridge between beed and a Franka Panda (protocol beed.panda.v1).

The bridge runs on the robot's real-time PC, owns the 1 kHz control loop through franky, and
serves `robot/proto/panda.proto`. `python -m beed_panda_bridge --help` lists the options.
"""

__version__ = "0.1.0"
PROTOCOL_VERSION = 1
