# The DDA block unit as a ZeroMQ service.
FROM python:3.11-slim-bookworm
ENV PIP_NO_CACHE_DIR=1 PYTHONUNBUFFERED=1
WORKDIR /app
COPY pyproject.toml README.md ./
COPY services ./services
COPY orchestrator ./orchestrator
COPY fmus ./fmus
COPY scenarios ./scenarios
RUN python -m venv /venv && /venv/bin/pip install --upgrade pip && /venv/bin/pip install .
ENV PATH=/venv/bin:$PATH
RUN useradd --create-home cosim
USER cosim
EXPOSE 5556
CMD ["python", "-m", "services.dda", "--bind", "tcp://0.0.0.0:5556"]
