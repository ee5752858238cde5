# roomtrace daemon image: Debian 12, dependencies from the project's own install script.
#   docker build -f deploy/Dockerfile -t roomtrace .
#   docker run -p 8080:8080 -v roomtrace-data:/data -v $PWD/server.json:/etc/roomtrace.json roomtrace
# (listening on 0.0.0.0 needs tokens in the config; without them the daemon refuses.)
FROM debian:12 AS build
COPY . /src
WORKDIR /src
RUN bash deploy/install-deps.sh \
 && cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release -DROOMTRACE_TESTS=OFF -DROOMTRACE_BENCH=OFF \
 && cmake --build build

FROM debian:12
COPY --from=build /src/deploy/install-deps.sh /tmp/install-deps.sh
RUN bash /tmp/install-deps.sh && rm -rf /var/lib/apt/lists/*
COPY --from=build /src/build/bin/roomtrace /usr/local/bin/roomtrace
VOLUME /data
EXPOSE 8080
ENTRYPOINT ["/usr/local/bin/roomtrace", "serve", "--data", "/data", "--config", "/etc/roomtrace.json", "--listen", "0.0.0.0:8080"]
