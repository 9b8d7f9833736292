# A smooth bean-shaped loop drawn with a 1.5 cm line (training lines are 2.5 cm: issue 16).
# Drawn for the report's generalization suite (line_error_monitor.suite); a map_server
# map: dark pixels are the line.
image: bean_thin.png
mode: trinary
resolution: 0.0025
origin: [-1.9112, -1.0635, 0.0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.25
start: [-0.0000, -0.7560, 0.0014]
line_width: 0.015
