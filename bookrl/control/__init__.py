"""Control: nominal geometric controller, residual fusion, TCP targets and the release script."""
