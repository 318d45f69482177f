# efeplan: the HTTP service and its dashboard in a container.
#
#   docker build -t efeplan .
#   docker run -p 8080:8080 -v efeplan-data:/data efeplan
#   docker run -p 8080:8080 efeplan --db postgresql://efeplan@db.example:5432/efeplan
#     (several servers on one PostgreSQL database: docs/deploy.md)
#
# The build stage installs what it needs with the project's own
# scripts/bootstrap.sh, builds the release preset and runs the fast tests
# (all but the slow, browser, container, hardening and OpenAPI-validator ones). The runtime stage
# holds only the server, the dashboard's files and the shared libraries the
# server links. tests/container/smoke.sh builds and runs this file for real.

FROM debian:bookworm AS build
WORKDIR /src
# Bootstrap from the files it reads, so that this layer is reused while the
# package lists and the dashboard's lockfile stay the same.
COPY scripts/bootstrap.sh scripts/
COPY scripts/packages.d/ scripts/packages.d/
COPY web/package.json web/package-lock.json web/
RUN scripts/bootstrap.sh && rm -rf /var/lib/apt/lists/*
COPY . .
# Benchmarks are not part of the image or of its tests. The tests run here are
# the fast ones that need nothing beyond bootstrap without --test: not the
# slow, browser, container, hardening (crash loop, disk full) or Python client
# tests (their python3-venv, numpy and npm packages come with --test), nor the
# OpenAPI validator (its npm packages come with --test); the short fuzz run
# skips itself without clang.
RUN cmake --preset release -DEFEPLAN_BUILD_BENCH=OFF \
 && cmake --build --preset release -j "$(nproc)" \
 && ctest --preset release -LE "slow|web|container|hardening|python" -E "openapi\.validator" -j "$(nproc)" \
 && cmake --install build/release --prefix /opt/efeplan \
 && test -x /opt/efeplan/bin/efeplan-server \
 && test -f /opt/efeplan/share/efeplan/web/index.html \
 && test -f /opt/efeplan/share/efeplan/web/node_modules/plotly.js-cartesian-dist-min/plotly-cartesian.min.js

FROM debian:bookworm-slim
# The shared libraries efeplan-server links (read off `ldd` on the release
# binary; the check below fails the build when one is missing). libstdc++6,
# libgcc-s1 and libc6 are in the base image already.
RUN apt-get -o Acquire::Retries=3 update \
 && DEBIAN_FRONTEND=noninteractive apt-get -o Acquire::Retries=3 install -y --no-install-recommends \
      libnlopt-cxx0 libcpp-httplib0.11 libsqlite3-0 libpq5 libssl3 zlib1g libbrotli1 \
 && apt-get clean \
 && rm -rf /var/lib/apt/lists/* \
 && groupadd --system --gid 10001 efeplan \
 && useradd --system --uid 10001 --gid efeplan --home-dir /data --no-create-home \
      --shell /usr/sbin/nologin efeplan \
 && mkdir -p /data \
 && chown efeplan:efeplan /data
COPY --from=build /opt/efeplan/bin/efeplan-server /usr/local/bin/efeplan-server
# The dashboard: index.html, its modules and styles, and the one npm package it
# loads at run time (Plotly's cartesian bundle under node_modules/).
COPY --from=build /opt/efeplan/share/efeplan/web/ /usr/local/share/efeplan/web/
RUN ! ldd /usr/local/bin/efeplan-server | grep "not found" \
 && /usr/local/bin/efeplan-server --version

ENV EFEPLAN_HOST=0.0.0.0 \
    EFEPLAN_PORT=8080 \
    EFEPLAN_DB=/data/efeplan.db \
    EFEPLAN_WEB_ROOT=/usr/local/share/efeplan/web
USER efeplan
WORKDIR /data
VOLUME /data
EXPOSE 8080
# bash's /dev/tcp speaks just enough HTTP for GET /healthz, so the image needs
# no curl; healthy means the status line says 200.
HEALTHCHECK --interval=30s --timeout=5s --start-period=10s --retries=3 \
  CMD ["bash", "-c", "exec 3<>/dev/tcp/127.0.0.1/${EFEPLAN_PORT} && printf 'GET /healthz HTTP/1.0\\r\\nHost: localhost\\r\\n\\r\\n' >&3 && read -r -t 4 _ code _ <&3 && [ \"$code\" = 200 ]"]
ENTRYPOINT ["/usr/local/bin/efeplan-server"]
