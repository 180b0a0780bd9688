# The fleet as separate services: the broker (a zenoh router), the teachers of the three setups,
# and the three agents (right arm SGIM-PB, left arm SGIM-TL from the right arm's dataset,
# physical robot SGIM-PB), all zenoh clients of the broker's router on the compose network.
# Multicast scouting is off in every process; the only endpoint is the broker's.
#
# Run it (from the repository's root; README.md, "The fleet"):
#
#   mkdir -p results/compose
#   SGIM_UID=$(id -u) SGIM_GID=$(id -g) docker compose up --build --attach-dependencies --exit-code-from done done
#
# - Outputs land in ./results/compose/ (broker/, right/, left/, physical/), written as the host's
#   user (SGIM_UID:SGIM_GID, 1000:1000 when unset): create the folder first, or Docker creates
#   it as root and the services cannot write in it.
# - `up ... done` ends when the agents end: `done` waits for every agent to complete
#   successfully, and --exit-code-from (which implies --abort-on-container-exit) then stops the
#   broker and the teachers; the command's exit status is done's, non-zero when an agent failed.
# - Every up is a new run: `new-run` first moves the folder's earlier results into
#   ./results/compose/earlier/TIME-XXXX/, so the broker starts on an empty datasets folder (a
#   broker on an old one refuses another run's records under the same learner names, and takes
#   the same run's for duplicates: docs/fleet.md, "Durability").
#
# tests/compose.rs runs these services as processes (no container engine runs there) and checks
# what a container needs: the paths in the image (Dockerfile), the dependencies, the healthchecks.
# What every service shares (no anchor merges another: nested merge keys are read differently
# by different YAML libraries).
x-base: &base
  build: .
  image: sgim
  user: "${SGIM_UID:-1000}:${SGIM_GID:-1000}"
  volumes:
    - ./results/compose:/data

x-teacher-health: &teacher-health
  healthcheck:
    # The teachers write their ready file once they serve (`sgim teacher --ready-file`).
    test: ["CMD-SHELL", "test -f /tmp/ready"]
    interval: 1s
    retries: 60

services:
  new-run:
    <<: *base
    entrypoint: ["sh", "-c"]
    command:
      - |
        set -eu
        cd /data
        if [ -n "$$(ls -A | grep -vx earlier)" ]; then
          mkdir -p earlier
          run=$$(mktemp -d "earlier/$$(date -u +%Y%m%dT%H%M%SZ)-XXXX")
          ls -A | grep -vx earlier | while read -r f; do mv -- "$$f" "$$run/"; done
          echo "the earlier results are in results/compose/$$run"
        fi
    restart: "no"

  broker:
    <<: *base
    command: ["broker", "--zenoh", "configs/zenoh/router.json5", "--listen", "tcp/0.0.0.0:7447", "--out", "/data/broker"]
    stop_signal: SIGTERM
    depends_on:
      new-run:
        condition: service_completed_successfully
    healthcheck:
      # The broker's datasets folder exists once it serves.
      test: ["CMD-SHELL", "test -d /data/broker/datasets"]
      interval: 1s
      retries: 60

  teachers-right:
    <<: [*base, *teacher-health]
    command: ["teacher", "--setup", "configs/setups/simulation.toml", "--zenoh", "configs/zenoh/client-docker.json5",
              "--ready-file", "/tmp/ready"]
    depends_on:
      broker:
        condition: service_healthy

  teachers-left:
    <<: [*base, *teacher-health]
    command: ["teacher", "--setup", "configs/setups/left-arm.toml", "--zenoh", "configs/zenoh/client-docker.json5",
              "--ready-file", "/tmp/ready"]
    depends_on:
      broker:
        condition: service_healthy

  teachers-physical:
    <<: [*base, *teacher-health]
    command: ["teacher", "--setup", "configs/setups/physical.toml", "--zenoh", "configs/zenoh/client-docker.json5",
              "--ready-file", "/tmp/ready"]
    depends_on:
      broker:
        condition: service_healthy

  agent-right:
    <<: *base
    command: ["agent", "--name", "right", "--setup", "configs/setups/simulation.toml", "--algorithm", "SGIM-PB",
              "--iterations", "25000", "--seed", "1", "--out", "/data/right",
              "--zenoh", "configs/zenoh/client-docker.json5"]
    restart: "no"
    depends_on:
      broker:
        condition: service_healthy
      teachers-right:
        condition: service_healthy

  agent-left:
    <<: *base
    command: ["agent", "--name", "left", "--setup", "configs/setups/left-arm.toml", "--algorithm", "SGIM-TL",
              "--transfer-from", "right", "--iterations", "25000", "--seed", "2", "--out", "/data/left",
              "--zenoh", "configs/zenoh/client-docker.json5"]
    restart: "no"
    depends_on:
      broker:
        condition: service_healthy
      teachers-left:
        condition: service_healthy
      agent-right:
        condition: service_completed_successfully

  agent-physical:
    <<: *base
    command: ["agent", "--name", "physical", "--setup", "configs/setups/physical.toml", "--algorithm", "SGIM-PB",
              "--iterations", "20000", "--seed", "3", "--out", "/data/physical", "--live-transfer",
              "--zenoh", "configs/zenoh/client-docker.json5"]
    restart: "no"
    depends_on:
      broker:
        condition: service_healthy
      teachers-physical:
        condition: service_healthy

  # The end of the run: `docker compose up --exit-code-from done done` returns when it does.
  done:
    <<: *base
    entrypoint: ["sh", "-c"]
    command: ["echo \"the fleet's run is done: results/compose/ (earlier runs: results/compose/earlier/)\""]
    restart: "no"
    depends_on:
      agent-right:
        condition: service_completed_successfully
      agent-left:
        condition: service_completed_successfully
      agent-physical:
        condition: service_completed_successfully
