# Two roomtrace daemons on one PostgreSQL queue and one shared data volume.
#   docker build -f deploy/Dockerfile -t roomtrace .
#   ROOMTRACE_TOKEN_SHA256=$(printf %s "$TOKEN" | sha256sum | cut -d' ' -f1) docker compose -f deploy/compose.yaml up
# Then either daemon (ports 8081, 8082, or a load balancer in front of both) takes uploads,
# jobs and status reads; a job runs on whichever daemon is free; a daemon that dies loses
# its jobs to the other after lease_s.
name: roomtrace
services:
  postgres:
    image: postgres:15
    environment:
      POSTGRES_USER: roomtrace
      POSTGRES_PASSWORD: roomtrace
      POSTGRES_DB: roomtrace
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      # Over TCP: on a new volume the image's init server answers on the socket only, and a
      # daemon started then cannot connect and exits.
      test: ["CMD", "pg_isready", "-h", "127.0.0.1", "-U", "roomtrace", "-d", "roomtrace"]
      interval: 2s
      retries: 30

  roomtrace-1: &daemon
    image: roomtrace
    depends_on:
      postgres:
        condition: service_healthy
    environment:
      ROOMTRACE_STORE: postgresql://roomtrace:roomtrace@postgres:5432/roomtrace
    configs:
      - source: roomtrace
        target: /etc/roomtrace.json
    volumes:
      - data:/data          # uploads/, jobs/: every daemon of the queue mounts the same folder
    ports:
      - "8081:8080"
    stop_signal: SIGTERM     # running jobs go back to the queue
    stop_grace_period: 30s
    healthcheck:
      test: ["CMD", "curl", "-fsS", "http://127.0.0.1:8080/readyz"]
      interval: 5s
  roomtrace-2:
    <<: *daemon
    ports:
      - "8082:8080"

configs:
  roomtrace:
    content: |
      { "workers": 1, "lease_s": 30, "tokens": [ { "tenant": "default", "sha256": "${ROOMTRACE_TOKEN_SHA256:?set ROOMTRACE_TOKEN_SHA256}" } ] }

volumes:
  pgdata:
  data:
