# conda env create -f environment.yml && conda activate mrdlib && pip install -e . --no-deps
# CPU PyTorch from conda-forge; the pip section holds what conda-forge lacks or pins differently.
# tests/test_packaging.py keeps this list in step with pyproject.toml.
name: mrdlib
channels:
  - conda-forge
dependencies:
  - python=3.11
  - pytorch-cpu=2.13
  - numpy>=1.26
  - scipy>=1.11
  - librosa>=0.10.2
  - pysoundfile>=0.12
  - matplotlib>=3.8
  - networkx>=3.2
  - safetensors>=0.4
  - tqdm>=4.66
  - accelerate>=0.30
  - imageio>=2.34
  - imageio-ffmpeg>=0.5
  - pretty_midi>=0.2.10
  - mir_eval>=0.7
  - trimesh>=4.0
  - jupyterlab>=4.0
  - ipywidgets>=8.1
  - ipykernel>=6.29
  - nbclient>=0.10
  - nbformat>=5.10
  - nbstripout>=0.7
  - jupytext>=1.16
  - pytest>=8.0
  - pytest-timeout>=2.3
  - hypothesis>=6.100
  - nbval>=0.11
  - pip
  - pip:
      - ema-pytorch>=0.5
      - pyrender==0.1.45
      - bvh>=0.3
      - ruff==0.17.7
