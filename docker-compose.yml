# The fleet as separate services (`docker compose up`): the broker (a zenoh router), the teachers
# of the three setups, and the three agents (right arm SGIM-PB, left arm SGIM-TL from the right
# arm's dataset, physical robot SGIM-PB), all zenoh clients of the broker's router on the
# compose network. Outputs land in ./results/compose/. Multicast scouting is off in every
# process; the only endpoint is the broker's.
x-client: &client
  build: .
  image: sgim
  volumes:
    - ./results/compose:/data
  depends_on:
    broker:
      condition: service_healthy

services:
  broker:
    build: .
    image: sgim
    command: ["broker", "--zenoh", "configs/zenoh/router.json5", "--listen", "tcp/0.0.0.0:7447", "--out", "/data/broker"]
    volumes:
      - ./results/compose:/data
    stop_signal: SIGTERM
    healthcheck:
      # The broker's datasets folder exists once it serves.
      test: ["CMD-SHELL", "test -d /data/broker/datasets"]
      interval: 1s
      retries: 60

  teachers-right:
    <<: *client
    command: ["teacher", "--setup", "configs/setups/simulation.toml", "--zenoh", "configs/zenoh/client-docker.json5"]

  teachers-left:
    <<: *client
    command: ["teacher", "--setup", "configs/setups/left-arm.toml", "--zenoh", "configs/zenoh/client-docker.json5"]

  teachers-physical:
    <<: *client
    command: ["teacher", "--setup", "configs/setups/physical.toml", "--zenoh", "configs/zenoh/client-docker.json5"]

  agent-right:
    <<: *client
    command: ["agent", "--name", "right", "--setup", "configs/setups/simulation.toml", "--algorithm", "SGIM-PB",
              "--iterations", "25000", "--seed", "1", "--out", "/data/right",
              "--zenoh", "configs/zenoh/client-docker.json5"]
    restart: "no"

  agent-left:
    <<: *client
    command: ["agent", "--name", "left", "--setup", "configs/setups/left-arm.toml", "--algorithm", "SGIM-TL",
              "--transfer-from", "right", "--iterations", "25000", "--seed", "2", "--out", "/data/left",
              "--zenoh", "configs/zenoh/client-docker.json5"]
    restart: "no"
    depends_on:
      agent-right:
        condition: service_completed_successfully

  agent-physical:
    <<: *client
    command: ["agent", "--name", "physical", "--setup", "configs/setups/physical.toml", "--algorithm", "SGIM-PB",
              "--iterations", "20000", "--seed", "3", "--out", "/data/physical", "--live-transfer",
              "--zenoh", "configs/zenoh/client-docker.json5"]
    restart: "no"
