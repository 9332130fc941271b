# rmp in a container: CPU-only torch, the tested versions from constraints.txt.
FROM python:3.11-slim

ENV PIP_NO_CACHE_DIR=1 PYTHONUNBUFFERED=1 OMP_NUM_THREADS=1 MPLBACKEND=Agg

RUN useradd --create-home --uid 1000 rmp
WORKDIR /home/rmp/app
COPY --chown=rmp:rmp . .
RUN mkdir -p /home/rmp/app/outputs /home/rmp/.cache/rmpcli && chown -R rmp:rmp /home/rmp
# PyPI's default Linux torch wheel is a ~6 GB CUDA build: pass the CPU wheel index of the
# PyTorch project as TORCH_INDEX_URL for a small image (empty = PyPI's default)
ARG TORCH_INDEX_URL=""
RUN if [ -n "$TORCH_INDEX_URL" ]; then pip install --index-url "$TORCH_INDEX_URL" torch==2.13.0; fi \
    && pip install -e . -c constraints.txt

USER rmp
ENV RMP_CONFIG_DIR=/home/rmp/app/conf
# compile the engine's kernels into the image (~1 min) so that the first run does not wait for them
RUN python -c "from rmpcli.bench.synthetic import synthetic_policy; import numpy as np; \
p = synthetic_policy(); p(np.zeros(7), np.zeros(7)); p.energy(np.zeros(7), np.zeros(7))"
ENTRYPOINT ["rmp"]
# the README's main job; mount a folder to keep its outputs: docker run --rm -v "$PWD/outputs:/home/rmp/app/outputs" rmp
CMD ["run", "task=drawer_closing"]
