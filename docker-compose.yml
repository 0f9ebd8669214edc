# Fluid, DDA and orchestrator as services on one network. The units listen on all of the
# container's interfaces (inside the compose network only: no ports are published); the
# orchestrator reaches them by service name and writes its outputs to ./out on the host.
#   docker compose up --build --abort-on-container-exit orchestrator
services:
  fluid:
    build: {context: ., dockerfile: docker/fluid.Dockerfile}
    command: ["python", "-m", "services.fluid", "--bind", "tcp://0.0.0.0:5555"]
    expose: ["5555"]
  dda:
    build: {context: ., dockerfile: docker/dda.Dockerfile}
    command: ["python", "-m", "services.dda", "--bind", "tcp://0.0.0.0:5556"]
    expose: ["5556"]
  orchestrator:
    build: {context: ., dockerfile: docker/orchestrator.Dockerfile}
    depends_on: [fluid, dda]
    volumes: ["./out:/app/out"]
    command:
      - run
      - scenarios/paper-caisson.toml
      - --out
      - out/compose-paper-caisson
      - --set
      - coupling.transport="zmq"
      - --set
      - coupling.fluid_endpoint="tcp://fluid:5555"
      - --set
      - coupling.dda_endpoint="tcp://dda:5556"
