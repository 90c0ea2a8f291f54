"""The half car's physics: parameters, road, MR damper and car kernels, simulator, metrics."""
