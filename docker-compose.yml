# The full stack of one run: the router with the run's access control, the conductor, the recorder
# and one service per role of the scenario, all from the image simrob:latest (`make image`).
#
#   make secrets                                   # per-user passwords in ./secrets (never committed)
#   docker compose up --abort-on-container-exit --exit-code-from conductor
#   docker-compose up --abort-on-container-exit --exit-code-from conductor    # Compose v1
#
# Over TLS links (mutual authentication, the passwords kept on top) add docker/compose.tls.yml and
# TLS_DIR, the certificate folder of `simrob certs --scenario S --out DIR --router-host router`
# (`make compose-up TLS=1` does both).
#
# Variables (environment or .env): SCENARIO (default trinity), SEED (1), TICKS (the scenario's),
# RUN_ID (<scenario>-s<seed>), IMAGE (simrob:latest), SECRETS_DIR (./secrets), RUNS_DIR (./runs),
# UID and GID (1000: the owner of the files the recorder writes to RUNS_DIR/<run id>/).
#
# Every container gets only its own secret, bind-mounted read-only at /run/secrets/credentials; the
# router gets the dictionary of every user. The conductor's exit ends the run: it prints one JSON
# line with the fingerprint, and compose stops the rest. Roles and the recorder stay up after their
# last tick until then, so that an early exit of one of them does not cut the recording short.
#
# Two networks meet only at the router, as separate hosts would: `control` (conductor, recorder) and
# `roles` (every role).
#
# Adding a role to the scenario is one more block under `services` like `world` below, named after
# the role, with its secret file.

x-simrob: &simrob
  image: ${IMAGE:-simrob:latest}
  environment: &run
    SCENARIO: ${SCENARIO:-trinity}
    SEED: ${SEED:-1}
    TICKS: ${TICKS:-}
    RUN_ID: ${RUN_ID:-}
  # The shell adds the run's options to the arguments (scenario, seed, ticks, run id; --out for the
  # recorder). With TLS_CERTS set (docker/compose.tls.yml) every tcp/ endpoint becomes tls/ and
  # --tls TLS_CERTS is added. With LINGER set (roles, recorder), a clean exit is followed by a wait
  # for compose's stop.
  entrypoint:
    - sh
    - -c
    - &run_options >-
      RUN="$${RUN_ID:-$$SCENARIO-s$$SEED}";
      if [ -n "$${TLS_CERTS:-}" ]; then
      for a; do shift; case "$$a" in tcp/*) a="tls/$${a#tcp/}";; esac; set -- "$$@" "$$a"; done;
      set -- "$$@" --tls "$$TLS_CERTS"; fi;
      set -- "$$@" --scenario "$$SCENARIO" --seed "$$SEED" --run-id "$$RUN" $${TICKS:+--ticks "$$TICKS"}
      $${OUT_DIR:+--out "$$OUT_DIR/$$RUN"};
      if [ -z "$${LINGER:-}" ]; then exec simrob "$$@"; fi;
      trap 'exit 0' TERM INT;
      simrob "$$@" || exit $$?;
      sleep infinity & wait
    - simrob

# A role of the scenario: `command` is its name; its secret is SECRETS_DIR/<role>.
x-role: &role
  <<: *simrob
  environment: &role_env
    <<: *run
    LINGER: "1"
  depends_on: &after_router
    router:
      condition: service_healthy
  networks: [roles]
  entrypoint:
    - sh
    - -c
    - *run_options
    - simrob
    - node
    - --connect
    - tcp/router:7447
    - --credentials
    - /run/secrets/credentials

services:
  router:
    <<: *simrob
    command: [router, --listen, "tcp/0.0.0.0:7447", --credentials, /run/secrets/credentials]
    networks: [control, roles]
    volumes:
      - {type: bind, source: "${SECRETS_DIR:-./secrets}/credentials.txt", target: /run/secrets/credentials, read_only: true}
    healthcheck:
      test: [CMD, python, -c, "import socket; socket.create_connection(('127.0.0.1', 7447), 1).close()"]
      interval: 1s
      timeout: 2s
      retries: 30

  conductor:
    <<: *simrob
    depends_on: *after_router
    networks: [control]
    command: [conductor, --connect, tcp/router:7447, --credentials, /run/secrets/credentials]
    volumes:
      - {type: bind, source: "${SECRETS_DIR:-./secrets}/conductor", target: /run/secrets/credentials, read_only: true}

  recorder:
    <<: *role
    command: recorder
    networks: [control]
    environment:
      <<: *role_env
      OUT_DIR: /simrob/runs
    user: "${UID:-1000}:${GID:-1000}"
    volumes:
      - {type: bind, source: "${SECRETS_DIR:-./secrets}/recorder", target: /run/secrets/credentials, read_only: true}
      - {type: bind, source: "${RUNS_DIR:-./runs}", target: /simrob/runs}

  # One block per role of the scenario.
  world:
    <<: *role
    command: world
    volumes: [{type: bind, source: "${SECRETS_DIR:-./secrets}/world", target: /run/secrets/credentials, read_only: true}]

  vital:
    <<: *role
    command: vital
    volumes: [{type: bind, source: "${SECRETS_DIR:-./secrets}/vital", target: /run/secrets/credentials, read_only: true}]

  localizer:
    <<: *role
    command: localizer
    volumes: [{type: bind, source: "${SECRETS_DIR:-./secrets}/localizer", target: /run/secrets/credentials, read_only: true}]

  functional:
    <<: *role
    command: functional
    volumes: [{type: bind, source: "${SECRETS_DIR:-./secrets}/functional", target: /run/secrets/credentials, read_only: true}]

  deliberative:
    <<: *role
    command: deliberative
    volumes: [{type: bind, source: "${SECRETS_DIR:-./secrets}/deliberative", target: /run/secrets/credentials, read_only: true}]

  # Publishes the scenario's [[events]] and the operator's (`simrob goal`, `simrob edit`).
  director:
    <<: *role
    command: director
    volumes: [{type: bind, source: "${SECRETS_DIR:-./secrets}/director", target: /run/secrets/credentials, read_only: true}]

networks:
  control:
  roles:
