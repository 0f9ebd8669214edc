# The DDA block unit as a ZeroMQ service.
FROM python:3.11-slim-bookworm
ENV PIP_NO_CACHE_DIR=1 PYTHONUNBUFFERED=1
WORKDIR /app
COPY pyproject.toml README.md ./
COPY services ./services
COPY orchestrator ./orchestrator
COPY fmus ./fmus
COPY scenarios ./scenarios
COPY docker/ping.py ./docker/ping.py
RUN python -m venv /venv && /venv/bin/pip install --upgrade pip && /venv/bin/pip install .
ENV PATH=/venv/bin:$PATH
# Any user id may run the image (compose passes the host user's): caches go where anyone may
# write, not under a home directory that user may not have.
ENV NUMBA_CACHE_DIR=/tmp/numba-cache MPLCONFIGDIR=/tmp/matplotlib
RUN useradd --create-home cosim
USER cosim
EXPOSE 5556
CMD ["python", "-m", "services.dda", "--bind", "tcp://0.0.0.0:5556"]
