%YAML:1.0
---
image_width: 1280
image_height: 960
M1: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 1300.0, 0.0, 646.1015552575112, 0.0, 1300.0, 476.1337835547432, 0.0, 0.0, 1.0 ]
D1: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ 0.0, 0.0, 0.0, 0.0, 0.0 ]
M2: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 1300.0, 0.0, 646.1015552575112, 0.0, 1300.0, 476.1337835547432, 0.0, 0.0, 1.0 ]
D2: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ 0.0, 0.0, 0.0, 0.0, 0.0 ]
R: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0 ]
T: !!opencv-matrix
   rows: 3
   cols: 1
   dt: d
   data: [ -0.12, -0.0, -0.0 ]
