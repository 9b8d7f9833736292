# Long 4-metre straights joined by 0.45 m half-turns, drawn with a 4 cm line.
# Drawn for the report's generalization suite (line_error_monitor.suite); a map_server
# map: dark pixels are the line.
image: long_straights.png
mode: trinary
resolution: 0.005
origin: [-0.3200, -0.3200, 0.0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.25
start: [1.0000, 0.0000, 0.0000]
line_width: 0.04
