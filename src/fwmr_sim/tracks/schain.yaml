# An S-chain: both long sides are chains of alternating bends (0.3 m deep), half-turns at the
# ends.
# Drawn for the report's generalization suite (line_error_monitor.suite); a map_server
# map: dark pixels are the line.
image: schain.png
mode: trinary
resolution: 0.005
origin: [-1.1100, -0.6100, 0.0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.25
start: [0.6000, -0.3000, 0.0103]
line_width: 0.02
