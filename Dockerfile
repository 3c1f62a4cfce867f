# One image for every simrob role: the entrypoint is the `simrob` CLI.
#
#   docker build -t simrob .                                          # public python:3.11-slim base
#   docker build --build-arg BASE=simrob-base:bookworm -t simrob .    # local base (make base-image)
#
# Layers go from the least to the most often changed: settings, the pinned installer, the
# dependencies from the lock file constraints.txt, then the project itself, so that a source change
# reinstalls only the project (the steps after the source copy are kept few: each one costs a
# container commit).
ARG BASE=python:3.11-slim
FROM ${BASE}

# Both bases have python3; the Debian one has no `python` and no pip outside a venv.
ENV VIRTUAL_ENV=/opt/venv \
    PATH=/opt/venv/bin:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin \
    LANG=C.UTF-8 \
    PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PIP_ROOT_USER_ACTION=ignore \
    PIP_CERT=/etc/ssl/certs/ca-certificates.crt

RUN python3 -m venv /opt/venv \
 && useradd --create-home --uid 1000 --user-group --shell /usr/sbin/nologin simrob \
 && mkdir -p /simrob/runs \
 && chown -R simrob:simrob /simrob

WORKDIR /simrob
VOLUME ["/simrob/runs"]
ENTRYPOINT ["simrob"]
CMD ["--help"]

COPY docker/build-requirements.txt /tmp/build-requirements.txt
RUN pip install -q -r /tmp/build-requirements.txt

COPY constraints.txt /tmp/constraints.txt
RUN pip install -q --only-binary=:all: --no-deps -r /tmp/constraints.txt

COPY . /tmp/src
RUN pip install -q --no-deps --no-build-isolation /tmp/src \
 && pip check \
 && rm -rf /tmp/src

USER simrob
