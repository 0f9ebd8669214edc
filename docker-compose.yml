# Fluid, DDA and orchestrator as services on one network (the compose default network; no
# port is published to the host). The units listen on all of the container's interfaces and
# authenticate their client with ZeroMQ CURVE (protocol v2); the orchestrator reaches them by
# service name, once both answer a ping (healthcheck), and writes its outputs to ./out.
#
#   cosim keys keys                      # once: CURVE key pairs, mounted below as secrets
#   mkdir -p out                         # owned by you: the containers run with your ids
#   COSIM_UID=$(id -u) COSIM_GID=$(id -g) \
#     docker compose up --build --abort-on-container-exit --exit-code-from orchestrator
#
# The last command ends the whole stack when the run ends and returns the run's exit status.
# COSIM_DURATION_S shortens the run (default: the scenario's 30 s).

x-unit: &unit
  user: "${COSIM_UID:-1000}:${COSIM_GID:-1000}"
  environment:
    COSIM_KEYS_DIR: /run/secrets/cosim-keys
  # server.key_secret and the authorised client's public key for the service; the client's
  # secret key too, for the healthcheck's authenticated ping
  secrets:
    - {source: server_key_secret, target: /run/secrets/cosim-keys/server.key_secret}
    - {source: server_key, target: /run/secrets/cosim-keys/server.key}
    - {source: client_key, target: /run/secrets/cosim-keys/authorized_clients/client.key}
    - {source: client_key_secret, target: /run/secrets/cosim-keys/client.key_secret}
  volumes: ["./out:/app/out"]    # the OpenFOAM model writes its case under the run's folder

x-health: &health
  interval: 5s
  timeout: 10s
  retries: 24
  start_period: 20s

services:
  fluid:
    <<: *unit
    build: {context: ., dockerfile: docker/fluid.Dockerfile}
    command: ["python", "-m", "services.fluid", "--bind", "tcp://0.0.0.0:5555"]
    expose: ["5555"]
    healthcheck:
      <<: *health
      test: ["CMD", "python", "/app/docker/ping.py", "tcp://127.0.0.1:5555"]

  dda:
    <<: *unit
    build: {context: ., dockerfile: docker/dda.Dockerfile}
    command: ["python", "-m", "services.dda", "--bind", "tcp://0.0.0.0:5556"]
    expose: ["5556"]
    healthcheck:
      <<: *health
      test: ["CMD", "python", "/app/docker/ping.py", "tcp://127.0.0.1:5556"]

  orchestrator:
    build: {context: ., dockerfile: docker/orchestrator.Dockerfile}
    user: "${COSIM_UID:-1000}:${COSIM_GID:-1000}"
    depends_on:
      fluid: {condition: service_healthy}
      dda: {condition: service_healthy}
    environment:
      COSIM_KEYS_DIR: /run/secrets/cosim-keys
    secrets:
      - {source: client_key_secret, target: /run/secrets/cosim-keys/client.key_secret}
      - {source: client_key, target: /run/secrets/cosim-keys/client.key}
      - {source: server_key, target: /run/secrets/cosim-keys/server.key}
    volumes: ["./out:/app/out"]
    command:
      - run
      - scenarios/paper-caisson.toml
      - --out
      - out/compose-paper-caisson
      - --no-progress
      - --fluid
      - ${COSIM_FLUID:-auto}
      - --set
      - fluid.proceed_outside_validity=${COSIM_PROCEED_OUTSIDE_VALIDITY:-false}
      - --set
      - coupling.duration_s=${COSIM_DURATION_S:-30}
      - --set
      - coupling.transport="zmq"
      - --set
      - coupling.fluid_endpoint="tcp://fluid:5555"
      - --set
      - coupling.dda_endpoint="tcp://dda:5556"

secrets:
  server_key: {file: ./keys/server.key}
  server_key_secret: {file: ./keys/server.key_secret}
  client_key: {file: ./keys/client.key}
  client_key_secret: {file: ./keys/client.key_secret}
