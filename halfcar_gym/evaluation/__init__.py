"""Evaluation of policies on the environments: J with confidence intervals, the benchmark, the clairvoyant bound."""
