# Three tight hairpins (U-turns of 0.3 m radius, neighbouring lines 0.6 m apart).
# Drawn for the report's generalization suite (line_error_monitor.suite); a map_server
# map: dark pixels are the line.
image: hairpins.png
mode: trinary
resolution: 0.005
origin: [-0.3125, -0.3125, 0.0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.25
start: [1.5000, 0.0000, 0.0000]
line_width: 0.025
