image: dead_end.png
resolution: 0.005
origin: [0.0, 0.0, 0.0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.25
start: [1.3025, 0.1975, 3.141592653589793]
