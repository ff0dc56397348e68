"""dynamem: the Python client of dynamemd, persistent memory-based models and model-learning
agents per session, for robots and simulators on the network.

    import dynamem
    with dynamem.Client("127.0.0.1:50051") as client:
        client.create_session("pendulum", dynamem.SessionOptions().state(...).actions(...).agent("ps"))
        with client.control_loop("pendulum", client_id="robot-1") as loop:
            action = loop.start(state)
            ...

See docs/python.md. The API's messages and enums are dynamem.v1 (generated at build time).
"""

from dynamem._version import API_MAJOR, API_MINOR, __version__
from dynamem.client import ActResult, Client, LeadIns, Predictions, version_mismatch
from dynamem.control_loop import ControlLoop
from dynamem.errors import Error, FieldViolation, is_stream_break
from dynamem.ingest_stream import IngestStream
from dynamem.options import SessionOptions
from dynamem.remote_agent import Episode, remote_agent
from dynamem import v1

__all__ = [
    "API_MAJOR",
    "API_MINOR",
    "__version__",
    "ActResult",
    "Client",
    "ControlLoop",
    "Episode",
    "Error",
    "FieldViolation",
    "IngestStream",
    "LeadIns",
    "Predictions",
    "SessionOptions",
    "is_stream_break",
    "remote_agent",
    "v1",
    "version_mismatch",
]
