"""obman-gen: synthetic hand-object datasets in the style of ObMan (Hasson et al., CVPR 2019)."""
__version__ = "0.1.0"
