# The autolabel image: the API (`autolabel serve`) and the workers (`autolabel worker`).
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1
WORKDIR /app

# CPU torch first, from PyTorch's CPU index, at the pin `make` uses; the rest from PyPI.
COPY constraints.txt ./
RUN pip install -c constraints.txt --index-url https://download.pytorch.org/whl/cpu torch

COPY pyproject.toml README.md alembic.ini ./
COPY autolabel autolabel
COPY service service
COPY worker worker
COPY console console
COPY migrations migrations
# Editable, so that the migrations are read from /app/migrations (their versions are no package).
RUN pip install -c constraints.txt -e .
# Bytecode now: PYTHONDONTWRITEBYTECODE and the read-only /app would have every process compile
# the sources again (0.05 s of every `autolabel label`).
RUN python -m compileall -q autolabel service worker console

RUN useradd --create-home --uid 10001 autolabel && mkdir /app/data && chown autolabel /app/data
USER autolabel

ENV AUTOLABEL_HOST=0.0.0.0
EXPOSE 8000
CMD ["autolabel", "serve"]
