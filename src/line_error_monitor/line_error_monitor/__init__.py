"""Line-tracking error statistics, diagnostics, reports, plots and MCAP recordings."""
