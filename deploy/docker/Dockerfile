# dynamemd in a container: Debian 12 and Debian's packages only, built in one stage and run in
# another as a user of its own, with the database on a volume (/var/lib/dynamem). From the
# repository root:
#   docker build -f deploy/docker/Dockerfile -t dynamemd .
#   docker run -v dynamem:/var/lib/dynamem -p 50051:50051 -e DYNAMEM_INSECURE=1 dynamemd
# The entrypoint (entrypoint.sh) turns DYNAMEM_* variables into flags; docs/operations.md lists
# them. HEALTHCHECK asks the gRPC health service (healthcheck.py).
FROM debian:12 AS build
RUN apt-get update -qq \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
      build-essential cmake pkg-config libeigen3-dev libabsl-dev libboost-dev \
      libgrpc++-dev libprotobuf-dev protobuf-compiler protobuf-compiler-grpc libsqlite3-dev \
      libxxhash-dev libssl-dev libcsv-dev nlohmann-json3-dev libspdlog-dev libcpp-httplib-dev \
 && rm -rf /var/lib/apt/lists/*
COPY . /src
RUN cmake -S /src -B /build -DCMAKE_BUILD_TYPE=Release -DDYNAMEM_BUILD_TESTS=OFF \
      -DDYNAMEM_BUILD_BENCHMARKS=OFF \
 && cmake --build /build -j"$(nproc)" --target dynamemd dynamem \
 && install -m 0755 /build/bin/dynamemd /build/bin/dynamem /usr/local/bin/

FROM debian:12
RUN apt-get update -qq \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
      libgrpc++1.51 libprotobuf32 libabsl20220623 libsqlite3-0 libxxhash0 libssl3 libcsv3 \
      libspdlog1.10 libfmt9 libcpp-httplib0.11 python3 python3-grpcio \
 && rm -rf /var/lib/apt/lists/* \
 && useradd --system --uid 10001 --user-group --home-dir /var/lib/dynamem --create-home \
      --shell /usr/sbin/nologin dynamem \
 && chmod 0700 /var/lib/dynamem
COPY --from=build /usr/local/bin/dynamemd /usr/local/bin/dynamem /usr/local/bin/
COPY deploy/docker/entrypoint.sh /usr/local/bin/dynamemd-entrypoint
COPY deploy/docker/healthcheck.py /usr/local/bin/dynamemd-healthcheck
USER dynamem
VOLUME /var/lib/dynamem
# gRPC, and the metrics endpoint when DYNAMEM_METRICS_ADDRESS=0.0.0.0:9464.
EXPOSE 50051 9464
HEALTHCHECK --interval=10s --timeout=5s --start-period=120s --retries=3 \
  CMD ["/usr/local/bin/dynamemd-healthcheck"]
# SIGTERM drains the streams and checkpoints: give it --drain_timeout_s and the checkpoints.
STOPSIGNAL SIGTERM
ENTRYPOINT ["/usr/local/bin/dynamemd-entrypoint"]
