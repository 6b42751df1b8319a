# One learner, N actors and a recorder on one network:
#   docker compose -p rswa -f docker/compose.yaml up --scale actor=4
# Settings come from the environment: RSWA_CONFIG, RSWA_ENV, ROS_DOMAIN_ID.
# The run lives in the `runs` volume. A second `up` does not overwrite it: the learner refuses a run
# directory that holds a checkpoint; continue it with `-p resume:=/runs/run` as the learner command.

x-node: &node
  image: rswa:latest
  environment:
    ROS_DOMAIN_ID: "${ROS_DOMAIN_ID:-0}"
    MUJOCO_GL: egl
  networks: [rswa]
  volumes:
    - runs:/runs
  init: true

services:
  learner:
    <<: *node
    build:
      context: ..
      dockerfile: docker/Dockerfile
    command: ["rswa-learner", "--ros-args", "-p", "config:=${RSWA_CONFIG:-default}", "-p", "out:=/runs/run",
              "-p", "overrides:=['env=${RSWA_ENV:-InvertedPendulum-v5}']"]
  recorder:
    <<: *node
    command: ["rswa-recorder", "--ros-args", "-p", "bag:=/runs/bag"]
  actor:
    <<: *node
    depends_on: [learner, recorder]
    command: ["rswa-actor", "--ros-args", "-p", "env:=${RSWA_ENV:-InvertedPendulum-v5}", "-p", "min_subscribers:=2"]

volumes:
  runs: {}

networks:
  rswa: {}
