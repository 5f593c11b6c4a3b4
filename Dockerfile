# gaintune service: the API and its workers (`gaintune serve`), SQLite in the /data volume.
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    GAINTUNE_DATA_DIR=/data \
    GAINTUNE_CACHE_DIR=/opt/gaintune/cache \
    GAINTUNE_STUDIES_DIR=/app/studies

RUN useradd --create-home --uid 10001 gaintune

WORKDIR /app
COPY pyproject.toml README.md constraints.txt ./
COPY sim sim
COPY tuner tuner
COPY api api
COPY gaintune gaintune
COPY ident ident
COPY report report
COPY studies studies
# The same installation as `make` (the tested versions of constraints.txt), without the
# editable link: pip installs the package. Then every kernel is compiled into the image's
# own cache folder (content-keyed, `sim.cache`), so a container compiles nothing.
RUN pip install --no-cache-dir -c constraints.txt . \
    && gaintune warmup --arm \
    && mkdir -p /data \
    && chown -R gaintune:gaintune /data /opt/gaintune

USER 10001
VOLUME ["/data"]
EXPOSE 8000
HEALTHCHECK --interval=30s --timeout=5s --start-period=60s --retries=3 \
    CMD ["python", "-c", "import sys, urllib.request; sys.exit(urllib.request.urlopen('http://127.0.0.1:8000/healthz', timeout=4).status != 200)"]
CMD ["gaintune", "serve", "--host", "0.0.0.0"]
