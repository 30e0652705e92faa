# syntax=docker/dockerfile:1
# The epsqc daemon in a container (docs/http-api.md, "Running it: Docker"). From the repository
# root, so the whole source tree is the build context:
#
#   docker build -f deploy/Dockerfile -t epsqc .
#   docker run -d --name epsqc -p 8080:8080 -v epsqc-data:/var/lib/epsqc --stop-timeout 300 epsqc
#   docker exec epsqc epsqc token create --db /var/lib/epsqc/epsqc.db --role admin --name me
#
# --stop-timeout: on `docker stop` (SIGTERM) the daemon answers the requests in flight and
# finishes a running lab job before it exits; Docker's default of 10 s would SIGKILL it.
# deploy/Dockerfile.dockerignore keeps build/ (a host's CMake cache) out of the context.

# ---- build: the same set-up script and CMake preset as on a Debian 12 machine ----------------
FROM debian:12 AS build
ENV DEBIAN_FRONTEND=noninteractive
# setup.sh installs the toolchain and libraries (apt) and the web assets (npm ci of
# server/web/package-lock.json: the build needs the npm registry); `daemon`: not the browser
# and clang the tests need. What it installs stays in this stage only.
RUN apt-get update -qq && apt-get install -y -qq --no-install-recommends ca-certificates \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /src
COPY deploy/setup.sh deploy/setup.sh
COPY server/web/package.json server/web/package-lock.json server/web/
RUN deploy/setup.sh daemon && rm -rf /var/lib/apt/lists/*
COPY . .
# Only the executable: no tests, no benchmarks (their libraries are not needed to build it).
RUN cmake --preset release -DEPSQC_BUILD_TESTS=OFF -DEPSQC_BUILD_BENCHMARKS=OFF \
    && cmake --build --preset release --target epsqc \
    && strip build/release/epsqc \
    && build/release/epsqc --help >/dev/null

# ---- runtime: the binary and the shared libraries it links, nothing else -------------------
FROM debian:12-slim AS runtime
ENV DEBIAN_FRONTEND=noninteractive
# libsqlite3-0: the database; libssl3: TLS and token hashing; libmuparser2v5: expression
# effects (it links libgomp1); libnlopt0: the lab's optimisers; libfmt9: text tables;
# libdate-tz3 and tzdata: the shift calendar's time zones; curl: the health check. (Boost,
# Eigen, nlohmann-json and CLI11 are header-only; `ldd epsqc` lists exactly these.)
RUN apt-get update -qq \
    && apt-get install -y -qq --no-install-recommends \
       libsqlite3-0 libssl3 libmuparser2v5 libgomp1 libnlopt0 libfmt9 libdate-tz3 tzdata \
       libstdc++6 ca-certificates curl \
    && rm -rf /var/lib/apt/lists/*
RUN useradd --system --uid 10001 --user-group --home-dir /var/lib/epsqc \
      --shell /usr/sbin/nologin epsqc \
    && install -d -o epsqc -g epsqc -m 0750 /var/lib/epsqc
COPY --from=build /src/build/release/epsqc /usr/local/bin/epsqc
COPY --from=build /src/profiles /usr/local/share/epsqc/profiles
COPY --from=build /src/deploy/epsqc.json /usr/local/share/epsqc/epsqc.json
COPY --from=build /src/docs /usr/local/share/doc/epsqc
COPY --from=build /src/server/openapi.yaml /usr/local/share/doc/epsqc/openapi.yaml

# glibc malloc keeps freed memory instead of trimming it after every request: about 2x the
# submission throughput at +2 MiB RSS (deploy/epsqc.service explains; deploy/load.sh measures).
ENV GLIBC_TUNABLES=glibc.malloc.trim_threshold=67108864:glibc.malloc.mmap_threshold=4194304
USER epsqc
WORKDIR /var/lib/epsqc
# The SQLite database and its -wal/-shm files: keep them on a volume (not an overlay layer).
VOLUME ["/var/lib/epsqc"]
EXPOSE 8080
STOPSIGNAL SIGTERM
# /healthz answers 200 without a token once the database answers. The port is the CMD's: if
# you change --listen, change this too (or override with `docker run --health-cmd`).
HEALTHCHECK --interval=30s --timeout=5s --start-period=20s --retries=3 \
    CMD curl -fsS -o /dev/null http://127.0.0.1:8080/healthz || exit 1
ENTRYPOINT ["/usr/local/bin/epsqc"]
CMD ["serve", "--db", "/var/lib/epsqc/epsqc.db", "--listen", "0.0.0.0:8080"]
