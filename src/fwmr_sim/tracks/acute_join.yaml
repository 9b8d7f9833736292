# A rounded loop whose straight meets the return leg at about 30 degrees (a sharp 150-degree
# turn where the line leaves the camera view).
# Drawn for the report's generalization suite (line_error_monitor.suite); a map_server
# map: dark pixels are the line.
image: acute_join.png
mode: trinary
resolution: 0.005
origin: [-0.6084, -0.3150, 0.0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.25
start: [1.0000, 0.0000, 0.0000]
line_width: 0.03
