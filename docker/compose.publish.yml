# Publishes the router's port on the Docker host, for roles that run on other machines:
#
#   docker compose -f docker-compose.yml -f docker/compose.publish.yml up --scale world=0 \
#       --abort-on-container-exit --exit-code-from conductor
#   simrob node world --scenario trinity --connect tcp/<docker host>:7447 --credentials world.secret   # elsewhere
#
# ROUTER_PORT (default 7447) is the port on the Docker host.
services:
  router:
    ports: ["${ROUTER_PORT:-7447}:7447"]
