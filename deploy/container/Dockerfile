# VTONShoes server image: a build stage with the project's own installer and presets,
# and a runtime stage with only the libraries the binaries load, a non-root user, the
# models, catalog and page inside, and a health check on /readyz.
#
#   docker build -f deploy/container/Dockerfile -t vtonshoes/server .
#   docker run -p 50051:50051 -p 8080:8080 -p 9464:9464 vtonshoes/server
#
# The build and runtime steps are scripts (stage.sh, runtime-packages.sh, healthcheck)
# that tests/deploy/deploy_files_test.py runs on the CI machine, where no container
# engine is present; deploy/README.md says what that does not check.

FROM debian:12 AS build
WORKDIR /src
# The installer first, so that the package layer is cached across source changes.
COPY deploy/install-deps.sh deploy/install-deps.sh
COPY web/package.json web/package-lock.json web/
RUN bash deploy/install-deps.sh
COPY . .
RUN cmake --preset release -DVTON_BUILD_TESTS=OFF -DVTON_BUILD_BENCH=OFF \
 && cmake --build --preset release --target vton-server vton-client vton-loadtest vton_web \
 && deploy/container/stage.sh build/release /opt/vton \
 && deploy/container/runtime-packages.sh /opt/vton/bin/vton-server /opt/vton/bin/vton-client \
      /opt/vton/bin/vton-loadtest >/opt/vton/etc/runtime-packages.txt

FROM debian:12
COPY --from=build /opt/vton/etc/runtime-packages.txt /tmp/runtime-packages.txt
# The libraries the binaries load, plus Mesa's EGL drivers (loaded at run time, not
# linked: server-side rendering on llvmpipe or a GPU).
RUN apt-get update \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends \
      $(cat /tmp/runtime-packages.txt) libegl-mesa0 libgl1-mesa-dri libgbm1 ca-certificates \
 && rm -rf /var/lib/apt/lists/* /tmp/runtime-packages.txt \
 && useradd --system --uid 10001 --home-dir /opt/vton --shell /usr/sbin/nologin vton
COPY --from=build --chown=root:root /opt/vton /opt/vton
USER 10001:10001
# gRPC, the page and WebSocket sessions, metrics / health.
EXPOSE 50051 8080 9464
HEALTHCHECK --interval=10s --timeout=5s --start-period=20s --retries=3 CMD ["/opt/vton/bin/healthcheck", "127.0.0.1:9464"]
# SIGTERM drains: new sessions refused, open ones end with UNAVAILABLE ("reconnect").
STOPSIGNAL SIGTERM
ENTRYPOINT ["/opt/vton/bin/vton-server", "--config", "/opt/vton/etc/vton-server.yaml"]
