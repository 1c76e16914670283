"""One thin entry per pipeline stage.

Each ``run(cfg)`` reads its declared inputs and writes its declared outputs; dvc.yaml
(through the ``lla`` CLI) and the Prefect flow call the same functions.
"""
