# syntax=docker/dockerfile:1
#
# mabgrasp head and worker image (one image for both roles).
#
# Build from the repository root (the build context must be the repo root):
#
#     docker build -f docker/Dockerfile -t ghcr.io/mabgrasp/mabgrasp:0.1.0 .
#
# The base is the official Ray image whose Ray version and Python version match
# pyproject.toml (`ray[default]==2.61.0`, `requires-python = ">=3.11"`).
# tests/cluster/test_configs.py checks these ARG defaults against pyproject.toml,
# so bump them together with the project.

ARG RAY_VERSION=2.61.0
ARG PYTHON_TAG=py311
FROM rayproject/ray:${RAY_VERSION}-${PYTHON_TAG}

# ARGs declared before FROM are not visible inside the stage: re-declare them.
ARG RAY_VERSION
ARG PYTHON_TAG
ARG MABGRASP_VERSION=0.1.0

LABEL org.opencontainers.image.title="mabgrasp" \
      org.opencontainers.image.description="Distributed multi-armed-bandit grasp planning on Ray" \
      org.opencontainers.image.version="${MABGRASP_VERSION}" \
      org.opencontainers.image.licenses="MIT" \
      org.opencontainers.image.base.name="rayproject/ray:${RAY_VERSION}-${PYTHON_TAG}"

# The Ray image runs as user `ray` (uid 1000, gid 100) with HOME=/home/ray and
# its Python in /home/ray/anaconda3, which that user owns. Stay that user.
USER ray
ENV PYTHONUNBUFFERED=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1
WORKDIR /home/ray/mabgrasp-src

# 1) Dependencies only, from pyproject.toml, so that this layer is rebuilt only
#    when the dependency list changes, not on every source edit. ray[default] is
#    already in the base image at the pinned version, so pip leaves it alone.
#    README* is optional (the glob may match nothing; pyproject.toml always does).
COPY --chown=1000:100 pyproject.toml README* ./
RUN python -c "import tomllib; deps = tomllib.load(open('pyproject.toml', 'rb'))['project']['dependencies']; print('\n'.join(deps))" > /tmp/mabgrasp-requirements.txt \
    && pip install --no-cache-dir -r /tmp/mabgrasp-requirements.txt \
    && rm /tmp/mabgrasp-requirements.txt

# 2) The package itself, installed normally (not editable) with no further
#    dependency resolution, then the source copy is dropped.
COPY --chown=1000:100 mabgrasp ./mabgrasp
RUN pip install --no-cache-dir --no-deps . \
    && cd /home/ray \
    && rm -rf /home/ray/mabgrasp-src \
    && python -c "import ray, mabgrasp; assert ray.__version__ == '${RAY_VERSION}', ray.__version__" \
    && mabgrasp plan fish --grasps 100 --max-pulls 500 --json > /dev/null
# (The small plan above compiles the numba kernels into the image's cache, ~35 s
# once, so that no container pays it on its first plan.)

# Run from HOME so that `import mabgrasp` resolves to the installed package.
WORKDIR /home/ray
# No ENTRYPOINT/CMD override: the Ray cluster launcher and KubeRay supply the
# `ray start ...` commands themselves, exactly as with the stock Ray image.
