"""Stationary and Monte-Carlo analysis of the half car: linear models, covariance, equivalent
linearization, Monte-Carlo verification, damper identification, ISO 2631 comfort, sensitivities."""
