"""Exports of a rendered dataset into the layouts other code bases read (docs/dataset_format.md,
"Exports"): ``gsdf`` and ``alignsdf`` (per-sample SDF samples, posed meshes and their JSON/meta
files), ``ihoi`` (per-model SDF samples and the pose cache) and ``webdataset`` (tar shards of whole
samples for streaming). ``obman-gen export`` is
:func:`obman_gen.export.run.export_sdf_dataset` and :func:`obman_gen.export.webdataset.write_webdataset`.
"""
