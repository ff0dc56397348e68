# The API's contract, checked in CI (tests/proto: proto_lint and proto_breaking).
version: v2
modules:
  - path: proto
    excludes:
      - proto/convert  # C++ conversion code, no .proto files
lint:
  use:
    - STANDARD
  except:
    # Standard methods return the resource itself, as Google's API design guide has them
    # (AIP-131, AIP-133: Get and Create answer a Session, CreateSnapshot a Snapshot, GetStats the
    # session's Stats), not a wrapper per RPC; so a message may answer several RPCs.
    - RPC_RESPONSE_STANDARD_NAME
    - RPC_REQUEST_RESPONSE_UNIQUE
    # ExportSession's answer and ImportSession's request are the chunks of the export file
    # format: one message on both sides, so that a file streams back in unchanged.
    - RPC_REQUEST_STANDARD_NAME
    # The API's one service is named after the product, as the guide's examples name theirs
    # (`service Library`); its method paths (/dynamem.v1.Dynamem/...) are what proxies route.
    - SERVICE_SUFFIX
breaking:
  # FILE: nothing that breaks generated code (names, packages, field names and numbers, types)
  # or the wire. Checked against the released API, proto/released/dynamem-v1.binpb.
  use:
    - FILE
