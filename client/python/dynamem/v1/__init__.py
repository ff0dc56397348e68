"""dynamem.v1: the API's messages and enums, generated at build time from proto/dynamem/v1/ into
this folder (dynamem_pb2, dynamem_pb2_grpc, errors_pb2) and re-exported here:
dynamem.v1.Session, dynamem.v1.NORM_L2, dynamem.v1.VERDICT_ACCEPTED, ..."""

from dynamem.v1.dynamem_pb2 import *  # noqa: F401,F403
