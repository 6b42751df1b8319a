# rswa: the same environment `make` builds, from the same script and pins (scripts/bootstrap.sh,
# requirements.txt, constraints.txt). Build from the repository root:
#   docker build -f docker/Dockerfile -t rswa .
# TORCH_INDEX picks torch's build: the CPU wheel by default (actors, CPU learners); pass
# --build-arg TORCH_INDEX=https://download.pytorch.org/whl/cu128 for a GPU learner image.
FROM python:3.11-slim-bookworm

ARG TORCH_INDEX=https://download.pytorch.org/whl/cpu

# cmake and g++ build rswa_msgs; libegl1/libgl1 let MuJoCo run headless (MUJOCO_GL=egl).
# hadolint ignore=DL3008
RUN apt-get update \
    && apt-get install -y --no-install-recommends cmake g++ make libegl1 libgl1 \
    && rm -rf /var/lib/apt/lists/*

WORKDIR /opt/rswa
COPY requirements.txt constraints.txt Makefile ./
COPY scripts/ scripts/
COPY src/ src/

ENV RSWA_VENV=/opt/rswa/.venv \
    RSWA_PYTHON=python3.11 \
    PIP_EXTRA_INDEX_URL=${TORCH_INDEX} \
    PIP_NO_CACHE_DIR=1 \
    MUJOCO_GL=egl
RUN bash scripts/bootstrap.sh

ENV PATH=/opt/rswa/.venv/bin:$PATH
RUN useradd --uid 1000 --create-home rswa && mkdir /runs && chown 1000 /runs
USER 1000
VOLUME ["/runs"]
CMD ["rswa", "--help"]
