"""Orchestration behind the CLIs: datasets, training runs, evaluation runs."""
