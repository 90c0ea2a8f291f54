"""Stationary and Monte-Carlo analysis of the half car: linear models, covariance, equivalent linearization, verification, identification, comfort, sensitivities."""
