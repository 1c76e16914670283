"""One thin entry per pipeline stage: ``run(cfg, ...)`` reads declared inputs, writes declared outputs.

dvc.yaml (through the ``lla`` CLI) and the Prefect flow call the same functions.
"""
