# TLS links for docker-compose.yml: the router listens on tls/0.0.0.0:7447 only, asks every client for
# a certificate of the run's CA, and every client checks the router's (named `router`):
#
#   simrob certs --scenario trinity --out certs --router-host router
#   UID=$(id -u) GID=$(id -g) TLS_DIR=certs docker compose -f docker-compose.yml -f docker/compose.tls.yml \
#       up --abort-on-container-exit --exit-code-from conductor
#
# `make compose-up TLS=1` does both. TLS_DIR (no default) is the certificate folder; every container
# gets the run's ca.pem and only its own certificate and key, read-only at /run/tls, and TLS_CERTS
# tells the entrypoint to use them. The files are 0600, so every container runs as the owner of the
# folder: UID and GID (default 1000).
x-tls: &tls
  user: "${UID:-1000}:${GID:-1000}"
  environment:
    TLS_CERTS: /run/tls

x-ca: &ca {type: bind, source: "${TLS_DIR:?set TLS_DIR to the folder of `simrob certs --scenario S --out DIR --router-host router`}/ca.pem", target: /run/tls/ca.pem, read_only: true}

services:
  router:
    <<: *tls
    volumes:
      - *ca
      - {type: bind, source: "${TLS_DIR}/router.pem", target: /run/tls/router.pem, read_only: true}
      - {type: bind, source: "${TLS_DIR}/router.key", target: /run/tls/router.key, read_only: true}
  conductor:
    <<: *tls
    volumes:
      - *ca
      - {type: bind, source: "${TLS_DIR}/conductor.pem", target: /run/tls/conductor.pem, read_only: true}
      - {type: bind, source: "${TLS_DIR}/conductor.key", target: /run/tls/conductor.key, read_only: true}
  recorder:
    <<: *tls
    volumes:
      - *ca
      - {type: bind, source: "${TLS_DIR}/recorder.pem", target: /run/tls/recorder.pem, read_only: true}
      - {type: bind, source: "${TLS_DIR}/recorder.key", target: /run/tls/recorder.key, read_only: true}
  world:
    <<: *tls
    volumes:
      - *ca
      - {type: bind, source: "${TLS_DIR}/world.pem", target: /run/tls/world.pem, read_only: true}
      - {type: bind, source: "${TLS_DIR}/world.key", target: /run/tls/world.key, read_only: true}
  vital:
    <<: *tls
    volumes:
      - *ca
      - {type: bind, source: "${TLS_DIR}/vital.pem", target: /run/tls/vital.pem, read_only: true}
      - {type: bind, source: "${TLS_DIR}/vital.key", target: /run/tls/vital.key, read_only: true}
  localizer:
    <<: *tls
    volumes:
      - *ca
      - {type: bind, source: "${TLS_DIR}/localizer.pem", target: /run/tls/localizer.pem, read_only: true}
      - {type: bind, source: "${TLS_DIR}/localizer.key", target: /run/tls/localizer.key, read_only: true}
  functional:
    <<: *tls
    volumes:
      - *ca
      - {type: bind, source: "${TLS_DIR}/functional.pem", target: /run/tls/functional.pem, read_only: true}
      - {type: bind, source: "${TLS_DIR}/functional.key", target: /run/tls/functional.key, read_only: true}
  deliberative:
    <<: *tls
    volumes:
      - *ca
      - {type: bind, source: "${TLS_DIR}/deliberative.pem", target: /run/tls/deliberative.pem, read_only: true}
      - {type: bind, source: "${TLS_DIR}/deliberative.key", target: /run/tls/deliberative.key, read_only: true}
  director:
    <<: *tls
    volumes:
      - *ca
      - {type: bind, source: "${TLS_DIR}/director.pem", target: /run/tls/director.pem, read_only: true}
      - {type: bind, source: "${TLS_DIR}/director.key", target: /run/tls/director.key, read_only: true}
