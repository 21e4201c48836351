FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 \
    ERRAND_HOST=0.0.0.0 ERRAND_PORT=8000 \
    ERRAND_DATABASE_URL=sqlite+aiosqlite:////data/errand.db

RUN useradd --create-home --uid 10001 errand && mkdir /data && chown errand /data
WORKDIR /srv/errand
COPY pyproject.toml README.md alembic.ini ./
COPY app ./app
COPY migrations ./migrations
COPY web ./web
RUN pip install --no-cache-dir .  && chown -R errand /srv/errand

USER errand
EXPOSE 8000
VOLUME ["/data"]
HEALTHCHECK --interval=15s --timeout=3s --start-period=30s \
  CMD python -c "import urllib.request,sys; sys.exit(urllib.request.urlopen('http://127.0.0.1:8000/healthz', timeout=2).status != 200)"
CMD ["sh", "-c", "errand db upgrade && exec errand serve"]
