# gaintune service: the API and its workers (`gaintune serve`), SQLite in the /data volume.
# Stage 1 builds the wheel from the whole context (.dockerignore leaves out venvs, caches
# and results): what the wheel holds is what the package declares, so no COPY list can
# forget a folder. Stage 2 installs that wheel and nothing of the source tree.
FROM python:3.11-slim AS build
ENV PIP_NO_CACHE_DIR=1
WORKDIR /src
COPY . .
RUN pip wheel --no-deps --wheel-dir /dist .

FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    GAINTUNE_DATA_DIR=/data \
    GAINTUNE_CACHE_DIR=/opt/gaintune/cache

RUN useradd --create-home --uid 10001 gaintune

# The tested versions of constraints.txt, as `make` installs them. Then every kernel is
# compiled into the image's own cache folder (content-keyed, `gaintune.sim.cache`), so a
# container compiles nothing. The studies ship inside the package (`gaintune studies`).
COPY --from=build /src/constraints.txt /tmp/constraints.txt
COPY --from=build /dist /tmp/dist
RUN pip install --no-cache-dir -c /tmp/constraints.txt /tmp/dist/*.whl \
    && rm -rf /tmp/dist /tmp/constraints.txt \
    && gaintune warmup --arm \
    && mkdir -p /data \
    && chown -R gaintune:gaintune /data /opt/gaintune

USER 10001
WORKDIR /data
VOLUME ["/data"]
EXPOSE 8000
HEALTHCHECK --interval=30s --timeout=5s --start-period=60s --retries=3 \
    CMD ["python", "-c", "import sys, urllib.request; sys.exit(urllib.request.urlopen('http://127.0.0.1:8000/healthz', timeout=4).status != 200)"]
CMD ["gaintune", "serve", "--host", "0.0.0.0"]
