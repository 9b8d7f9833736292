image: default.png
mode: trinary
resolution: 0.005
origin: [-2.0625, -1.6625, 0.0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.25
start: [0.175, -1.4, 0.0]
line_width: 0.025
