"""sweeps: the paper's figures as job lists, run over worker processes, recorded in MLflow.

``python -m sweeps.run FIGURE`` runs a figure through the stages of :mod:`sweeps.run`;
``python -m sweeps.export FIGURE`` rebuilds its CSV tables from MLflow. See docs/sweeps.md.
"""
