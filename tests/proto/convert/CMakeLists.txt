# proto/convert: dynamem_wire's conversions, both ways, and the replica mapping.
dynamem_test(convert_test SOURCES convert_test.cc LIBS dynamem_wire)
dynamem_test(round_trip_test SOURCES round_trip_test.cc LIBS dynamem_wire)
# The replica mapping against a bitwise CRC-32 and HAProxy's values.
dynamem_test(replica_test SOURCES replica_test.cc LIBS dynamem_wire)
# The daemon's defaults for a robot's unset options against core's NewSessionAgentConfig.
dynamem_test(new_session_defaults_test SOURCES new_session_defaults_test.cc LIBS dynamem_wire)
